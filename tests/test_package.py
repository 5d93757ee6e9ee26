"""One installable package: the links that make it from the folders, the wheel, a fresh install
used from an empty folder, a read-only install, an editable install without setuptools' import
finder, a checkout without links, and imports that a user's own ``model.py`` or ``agents/``
cannot shadow."""

from __future__ import annotations

import contextlib
import fnmatch
import os
import shutil
import signal
import socket
import subprocess
import sys
import sysconfig
import time
import tomllib
import urllib.request
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DEV_SITE = Path(sysconfig.get_paths()["purelib"])
SETUPTOOLS = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
# Building the wheel and the editable install both write into the checkout (build/,
# src/*.egg-info): under pytest-xdist these tests share one worker (make test: --dist
# loadgroup), or two builds at once could trip over each other's files.
pytestmark = pytest.mark.xdist_group("package-builds")


def run(cmd: list[str], **kwargs) -> subprocess.CompletedProcess:
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=900, **kwargs)
    assert result.returncode == 0, f"{cmd}\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}"
    return result


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(out),
            str(ROOT),
        ]
    )
    (found,) = out.glob("swarm_forage-*.whl")
    return found


def fresh_venv(wheel: Path, root: Path) -> Path:
    """A new venv with only the wheel installed; dependencies come from this environment."""
    venv = root / "venv"
    run([sys.executable, "-m", "venv", str(venv)])
    code = "import sysconfig; print(sysconfig.get_paths()['purelib'])"
    site = Path(run([str(venv / "bin" / "python"), "-c", code]).stdout.strip())
    # Dependencies come from this environment: its packages, and the data files they install
    # into the prefix (Jupyter's widget configuration, Solara's offline assets).
    (site / "_forage_deps.pth").write_text(f"{DEV_SITE}\n")
    for shared in ("etc", "share"):
        (venv / shared).symlink_to(Path(sys.prefix) / shared, target_is_directory=True)
    pip = [str(venv / "bin" / "python"), "-m", "pip", "install", "-q", "--no-deps", "--no-index"]
    run([*pip, str(wheel)])
    return venv


@dataclass
class Install:
    """A fresh install that its user cannot write into (as a system-wide one is), and what the
    user's first command on it printed, and their second."""

    venv: Path
    package: Path
    env: dict[str, str]  # the user's: a home of their own, with an empty cache
    cache: Path  # where their compiled code goes
    work: Path  # the empty folder they work in
    first: subprocess.CompletedProcess
    again: subprocess.CompletedProcess

    def command(self, name: str, *args: str) -> list[str]:
        return as_user(self.venv, name, *args)


def as_user(venv: Path, name: str, *args: str) -> list[str]:
    """``name`` from ``venv``'s bin/, run as its user (root without its write override)."""
    return [*without_write_override(), str(venv / "bin" / name), *args]


@pytest.fixture(scope="module")
def fresh(wheel: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Install]:
    """One fresh, read-only install for every test of it. Its first use compiles the kernel
    code cold (the one cold compile in this file: it takes half a minute or more), and every
    test reads what that first use did or starts from the cache it wrote."""
    root = tmp_path_factory.mktemp("fresh")
    venv = fresh_venv(wheel, root)
    package = installed_package(venv)
    folders = [package, *(p for p in package.rglob("*") if p.is_dir())]
    for folder in folders:
        folder.chmod(0o555)
    home, work = root / "home", root / "empty"
    home.mkdir()
    work.mkdir()
    env = {"PATH": os.environ["PATH"], "HOME": str(home), "XDG_CACHE_HOME": str(home / "cache")}
    cache = home / "cache" / "swarm-forage" / "numba"
    args = ["run", "--policy", "greedy", "--runs", "2", "--steps", "300"]
    try:
        assert not cache.exists()
        first = run(as_user(venv, "forage", *args), env=env, cwd=work)
        again = run(as_user(venv, "forage", *args, "--out", "again"), env=env, cwd=work)
        yield Install(venv, package, env, cache, work, first, again)
    finally:
        for folder in folders:
            folder.chmod(0o755)
        # the background compiles its commands started (experiments/tiers.py) end with it
        with contextlib.suppress(FileNotFoundError):  # no pkill: they end on their own
            subprocess.run(["pkill", "-f", f"{venv}/bin/python -m swarm_forage.experiments.tiers"])


def installed_package(venv: Path) -> Path:
    code = "import swarm_forage, pathlib; print(pathlib.Path(swarm_forage.__file__).parent)"
    return Path(run([str(venv / "bin" / "python"), "-c", code], cwd="/").stdout.strip())


def test_the_links_are_the_one_way_from_the_folders_to_the_package() -> None:
    # package-dir is one root, src/, which holds one link; every package the build lists is
    # reached through the links and is the folder of its own name (the design card's layout).
    assert SETUPTOOLS["package-dir"] == {"": "src"}
    src = ROOT / "src"
    assert [p.name for p in src.iterdir() if not p.name.endswith(".egg-info")] == ["swarm_forage"]
    for package in SETUPTOOLS["packages"]:
        top, *sub = package.split(".")
        folder = ROOT.joinpath(*sub) if sub else ROOT / top
        assert src.joinpath(top, *sub).resolve() == folder.resolve(), package
    for link in (ROOT / "swarm_forage").iterdir():
        if link.is_symlink():  # relative, so that a copy or another checkout keeps them right
            assert os.readlink(link) == f"../{link.name}", link
    # and no folder reached through them that holds modules or shipped data is left out
    reached = set()
    for folder, _, files in os.walk(src / "swarm_forage", followlinks=True):
        package = ".".join(Path(folder).relative_to(src).parts)
        shipped = ["*.py", *SETUPTOOLS["package-data"].get(package, [])]
        if any(fnmatch.fnmatch(f, pattern) for f in files for pattern in shipped):
            reached.add(package)
    assert reached == set(SETUPTOOLS["packages"])


def test_an_editable_install_is_a_path_entry_without_a_warning(tmp_path: Path) -> None:
    # Any other layout makes setuptools install an import finder and warn, boxed, "Please be
    # careful with folders in your working directory with the same name as your package".
    code = (
        "import sys, warnings, zipfile, setuptools.build_meta as backend\n"
        "out = sys.argv[1]  # the backend rewrites sys.argv\n"
        "with warnings.catch_warnings(record=True) as caught:\n"
        "    warnings.simplefilter('always')\n"
        "    name = backend.build_editable(out)\n"
        "for w in caught:\n"
        "    print('> warning:', w.category.__name__, w.message)\n"
        "wheel = zipfile.ZipFile(f'{out}/{name}')\n"
        "for n in wheel.namelist():\n"
        "    if n.endswith('.pth') or n.endswith('.py'):\n"
        "        print('>', n, wheel.read(n).decode().strip())\n"
    )
    out = run([sys.executable, "-c", code, str(tmp_path)], cwd=ROOT).stdout
    # no warning, no finder module: one .pth file that puts src/ on sys.path
    said = [line for line in out.splitlines() if line.startswith("> ")]
    assert said == [f"> __editable__.swarm_forage-0.1.0.pth {ROOT / 'src'}"], out


def test_a_checkout_without_links_is_told_so(tmp_path: Path) -> None:
    # What git writes with core.symlinks=false (Windows' default): each link a small file that
    # holds its target.
    shutil.copytree(
        ROOT / "swarm_forage",
        tmp_path / "swarm_forage",
        symlinks=True,
        ignore=shutil.ignore_patterns("__pycache__"),
    )
    links = sorted(p for p in (tmp_path / "swarm_forage").iterdir() if p.is_symlink())
    assert links, "swarm_forage/ holds no links"
    for link in links:
        target = os.readlink(link)
        link.unlink()
        link.write_text(target)
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    names = ", ".join(link.name for link in links)
    for command in (
        [sys.executable, "-c", "import swarm_forage.model"],
        [sys.executable, str(ROOT / "tools" / "lint_imports.py"), str(tmp_path)],
    ):
        result = subprocess.run(command, capture_output=True, text=True, cwd=tmp_path, timeout=300)
        assert result.returncode != 0
        assert f"swarm_forage: {names} in {tmp_path / 'swarm_forage'} are plain files" in (
            result.stderr
        ), result.stderr
        assert "core.symlinks" in result.stderr


def test_the_wheel_holds_one_top_level_package_with_its_data(wheel: Path) -> None:
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names}
    assert {t for t in tops if not t.endswith(".dist-info")} == {"swarm_forage"}
    for shipped in (
        "swarm_forage/data/maps/default.txt",
        "swarm_forage/data/maps/second.txt",
        "swarm_forage/data/sweeps/tiny.toml",
        "swarm_forage/data/paper_table1.csv",
        "swarm_forage/model/rules.py",
        "swarm_forage/agents/policies/fifo_list.py",
        "swarm_forage/experiments/sweeps.py",
        "swarm_forage/visualization/app.py",
        "swarm_forage/envs/foraging_v0.py",
    ):
        assert shipped in names, shipped


def test_a_first_use_says_it_compiles_before_the_progress_bar_and_a_second_does_not(
    fresh: Install,
) -> None:
    said = "compiling the kernel code of the paper's nine policies, first use only ..."
    assert said in fresh.first.stderr
    assert fresh.first.stderr.index(said) < fresh.first.stderr.index("greedy set")
    # then the second tier, greedy's own kernel engine, handed to a background process
    later = "compiling the faster kernel code of greedy in the background on idle CPU"
    assert fresh.first.stderr.index(said) < fresh.first.stderr.index(later)
    assert "compiling" not in fresh.again.stderr  # cached now, or being compiled (its lock)


def test_a_fresh_install_works_from_an_empty_folder(fresh: Install) -> None:
    work = fresh.work
    assert (work / "results" / "run" / "runs.csv").is_file()
    policies = ["greedy", "epsilon-greedy", "fifo-list"]
    reproduce = ["reproduce", "--quick", "--workers", "2", "--policies", *policies]
    run(fresh.command("forage", *reproduce), env=fresh.env, cwd=work)
    for name in ("runs.csv", "table1.csv", "table1.md", "table1.png", "provenance.json"):
        assert (work / "results" / "reproduce" / name).is_file(), name
    run(fresh.command("forage", "sweep", "tiny", "--workers", "1"), env=fresh.env, cwd=work)
    export = fresh.command("forage", "export", str(work / "results" / "tiny"))
    rows = run(export, env=fresh.env, cwd=work).stdout.strip().splitlines()
    assert len(rows) == 1 + 8 * 3  # header, 8 tasks of 3 runs
    assert not (fresh.package / "results").exists()
    assert not (fresh.package / "data" / "results").exists()


def test_a_fresh_install_serves_the_app(fresh: Install, tmp_path: Path) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = subprocess.Popen(
        fresh.command("forage", "app", "--port", str(port), "--host", "127.0.0.1"),
        env=fresh.env,
        cwd=tmp_path,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 120
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=5) as answer:
                    assert answer.status == 200
                    assert b"solara" in answer.read().lower()
                    break
            except OSError:
                assert server.poll() is None, "the app server exited"
                assert time.monotonic() < deadline, "the app did not answer within 120 s"
                time.sleep(0.5)
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=30)


def without_write_override() -> list[str]:
    """As root, drop the capability to write where permissions forbid it (root ignores them)."""
    if os.geteuid() != 0:
        return []
    setpriv = shutil.which("setpriv")
    if setpriv is None:
        pytest.skip("needs setpriv (util-linux) to run without CAP_DAC_OVERRIDE")
    return [setpriv, "--bounding-set=-dac_override", "--inh-caps=-dac_override"]


def test_a_read_only_install_caches_compiled_code_per_user(fresh: Install) -> None:
    # the user's first command (the fixture's) found their cache empty and compiled into it;
    # a new process of theirs starts warm from it, and nothing is written into the package
    probe = (
        "from swarm_forage.model.kernel import KernelSet\n"
        "from swarm_forage.model.scenario import ForagingScenario\n"
        "import swarm_forage.model.jit as jit\n"
        "run = KernelSet(ForagingScenario(policy='greedy', runs=2, steps_per_run=200), 1)\n"
        "rows = sum(len(r) for r, _ in run.chunks())\n"
        "stats = run.engine.advance.stats\n"
        "print(jit.cache_dir(), rows, sum(stats.cache_hits.values()),"
        " sum(stats.cache_misses.values()))\n"
    )
    out = run(fresh.command("python", "-c", probe), env=fresh.env, cwd="/").stdout.split()
    assert out[0] == str(fresh.cache)
    assert out[1] == "2"
    assert (out[2], out[3]) == ("1", "0")  # loaded from the user's cache, not compiled
    assert any(fresh.cache.rglob("*.nbi"))
    assert not any(fresh.package.rglob("*.nbi")), (
        "nothing may be written into the installed package"
    )


def test_cached_code_of_older_rulebooks_is_dropped_and_this_ones_kept(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Each cached compilation's name ends with the digest of the rules it was compiled from;
    on import, those of other digests (bare hex ones from before digests were labels too) go."""
    from swarm_forage.model import jit

    folder = tmp_path / "numba" / "some_module"
    folder.mkdir(parents=True)
    ours = f"advance__metrics_0a1b2c3d4e_5f6a7b8c__{jit.SOURCE_DIGEST}-120.py313"
    # a function that indexes as C does has a marker before the digest (jit._C_INDEXED)
    ours_c = f"advance__paper_5f6a7b8c{jit._C_INDEXED}-121.py313"
    names = {
        "ours": [f"{ours}.nbi", f"{ours}.1.nbc", f"{ours_c}.nbi"],
        "older": [
            "advance__r0123456789a-120.py313.nbi",
            "advance__52547266e349-120.py313.nbi",
            "advance__paper_5f6a7b8c__cidx__r0123456789a-121.py313.nbi",
        ],
        "undigested": ["helper-12.py313.nbi"],
    }
    for name in [n for group in names.values() for n in group]:
        (folder / name).write_text("")
    monkeypatch.setattr(jit, "_CACHE_DIR", tmp_path / "numba")
    jit._prune_stale_cache()
    left = sorted(p.name for p in folder.iterdir())
    assert left == sorted(names["ours"] + names["undigested"])


def test_a_users_own_model_and_agents_do_not_shadow_the_package(tmp_path: Path) -> None:
    (tmp_path / "model.py").write_text("raise ImportError('the user model was imported')\n")
    (tmp_path / "agents").mkdir()
    (tmp_path / "agents" / "__init__.py").write_text("raise ImportError('user agents')\n")
    (tmp_path / "visualization.py").write_text("raise ImportError('user visualization')\n")
    code = (
        "import sys; sys.path.insert(0, sys.argv[1])\n"
        "from swarm_forage.model import ForagingModel\n"
        "from swarm_forage.agents.policies import REGISTRY\n"
        "import swarm_forage.visualization\n"
        "m = ForagingModel(policy='greedy', runs=1, steps_per_run=50, rng=1)\n"
        "m.run_set()\n"
        "import swarm_forage.model.rules as r\n"
        "assert 'model' not in sys.modules and 'agents' not in sys.modules, sorted(sys.modules)\n"
        "print(r.__name__, len(REGISTRY))\n"
    )
    # From the repository root too, where the card's own model/ and agents/ folders sit.
    for cwd in (tmp_path, ROOT):
        out = run([sys.executable, "-c", code, str(tmp_path)], cwd=cwd).stdout.split()
        assert out == ["swarm_forage.model.rules", "9"]
