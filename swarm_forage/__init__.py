"""swarm-forage: swarm robots learning to forage (Yogeswaran et al., IEEE SIS 2013).

One package, built from the project's folders: ``swarm_forage.model`` (the simulation: the
rulebook, the Mesa model and the compiled kernel), ``swarm_forage.agents`` (the Khepera robot and
its learning policies), ``swarm_forage.experiments`` (protocol, tables, sweeps, store),
``swarm_forage.visualization`` (the app) and ``swarm_forage.data`` (maps, sweep files, the
paper's table). ``swarm_forage.cli`` is the ``forage`` command.

In the source tree those subpackages are symbolic links here (``model -> ../model``, ...).
"""

import os
from importlib import import_module
from importlib.metadata import PackageNotFoundError, version
from typing import Any


def _links_checked_out_as_files(package: str) -> list[str]:
    """The links in ``package`` that a checkout without symbolic links wrote as plain files.

    git with ``core.symlinks=false`` (the default on Windows) writes a link as a small file that
    holds its target: ``model`` holding ``../model``. Such a file would otherwise surface later
    as a bare ``No module named 'swarm_forage.model'``, or as a lint that sees four modules.
    """
    found = []
    with os.scandir(package) as entries:
        for entry in entries:
            # a link's name has no suffix; an installed package has no such files at all
            if "." in entry.name or entry.is_symlink() or not entry.is_file():
                continue
            with open(entry.path, "rb") as file:
                if file.read(64).strip() == f"../{entry.name}".encode():
                    found.append(entry.name)
    return sorted(found)


if _broken := _links_checked_out_as_files(os.path.dirname(__file__)):
    raise ImportError(
        f"swarm_forage: {', '.join(_broken)} in {os.path.dirname(__file__)} are plain files,"
        " not links to the folders of the same name: this checkout was made without symbolic"
        " links (git's core.symlinks is false, the default on Windows). Turn links on (on"
        " Windows: Developer Mode, or run git as administrator), then"
        " `git config core.symlinks true` and `git checkout -- swarm_forage src`, or clone"
        " again with `git clone -c core.symlinks=true`."
    )

try:
    __version__ = version("swarm-forage")
except PackageNotFoundError:  # a source tree that is not installed
    __version__ = "0+unknown"

_LAZY = {
    "ForagingModel": "swarm_forage.model.model",
    "ForagingScenario": "swarm_forage.model.scenario",
    "simulate_set": "swarm_forage.model.kernel",
}


def __getattr__(name: str) -> Any:
    # Lazy: importing the package must not compile or import Mesa.
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'swarm_forage' has no attribute {name!r}")


__all__ = ["ForagingModel", "ForagingScenario", "__version__", "simulate_set"]
