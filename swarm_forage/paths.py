"""Where things are: the data shipped with the package, and where results go.

Shipped files (maps, sweep files, the paper's table) are package data of ``swarm_forage.data``,
read through ``importlib.resources`` so that they are found in a wheel install as in a source
tree. Results are never written into the package: they go to ``./results`` by default.
"""

from __future__ import annotations

from importlib.resources import files
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any


def data_file(*parts: str) -> Traversable:
    """A file (or folder) shipped in ``swarm_forage.data``, e.g. ``data_file("maps")``."""
    return files("swarm_forage.data").joinpath(*parts)


def shipped(folder: str, suffix: str) -> dict[str, Traversable]:
    """The shipped files of one kind, by name: ``shipped("maps", ".txt")["default"]``."""
    found = {}
    for entry in data_file(folder).iterdir():
        if entry.is_file() and entry.name.endswith(suffix):
            found[entry.name[: -len(suffix)]] = entry
    return dict(sorted(found.items()))


#: the kinds of shipped file a name may stand for: folder in ``swarm_forage.data``, suffix, noun
KINDS = {"map": ("maps", ".txt"), "world": ("worlds", ".toml"), "sweep": ("sweeps", ".toml")}


def resolve(kind: str, spec: str | Path, error: type[Exception] = ValueError) -> tuple[Any, str]:
    """A map, world or sweep file by its shipped name or by a path: ``(source, name)``.

    An existing path wins over a shipped name (a file ``default`` in the current folder is that
    file). ``error`` is raised with one sentence naming the shipped ones if neither is found.
    """
    folder, suffix = KINDS[kind]
    known = shipped(folder, suffix)
    path = Path(spec)
    if str(spec) in known and not path.exists():
        return known[str(spec)], str(spec)
    if path.is_file():
        return path, str(path)
    names = ", ".join(known)
    raise error(f"{kind} {str(spec)!r} not found (known {folder}: {names}; or give a file path)")


def read_text(kind: str, spec: str | Path, error: type[Exception] = ValueError) -> tuple[str, str]:
    """The text of a map, world or sweep file named as ``resolve`` takes it: ``(text, name)``."""
    source, name = resolve(kind, spec, error)
    try:
        return source.read_text(encoding="utf-8"), name
    except (OSError, UnicodeDecodeError) as err:
        raise error(f"{kind} {str(spec)!r} cannot be read: {err}") from None


def results_dir(name: str) -> Path:
    """The default output folder of a command: ``./results/<name>`` in the current directory."""
    return Path.cwd() / "results" / name
