"""One installable package: the wheel, a fresh install used from an empty folder, a read-only
install, and imports that a user's own ``model.py`` or ``agents/`` cannot shadow."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import sysconfig
import time
import urllib.request
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DEV_SITE = Path(sysconfig.get_paths()["purelib"])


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


@pytest.fixture(scope="module")
def fresh(wheel: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return fresh_venv(wheel, tmp_path_factory.mktemp("fresh"))


def installed_package(venv: Path) -> Path:
    code = "import swarm_forage, pathlib; print(pathlib.Path(swarm_forage.__file__).parent)"
    return Path(run([str(venv / "bin" / "python"), "-c", code], cwd="/").stdout.strip())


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


def test_a_fresh_install_works_from_an_empty_folder(fresh: Path, tmp_path: Path) -> None:
    forage = str(fresh / "bin" / "forage")
    work = tmp_path / "empty"
    work.mkdir()
    run([forage, "run", "--policy", "greedy", "--runs", "2", "--steps", "300"], cwd=work)
    assert (work / "results" / "run" / "runs.csv").is_file()
    run([forage, "reproduce", "--quick", "--workers", "2"], cwd=work)
    for name in ("runs.csv", "table1.csv", "table1.md", "table1.png", "provenance.json"):
        assert (work / "results" / "reproduce" / name).is_file(), name
    run([forage, "sweep", "tiny", "--workers", "1"], cwd=work)
    export = run([forage, "export", str(work / "results" / "tiny")], cwd=work).stdout
    assert len(export.strip().splitlines()) == 1 + 8 * 3  # header, 8 tasks of 3 runs
    package = installed_package(fresh)
    assert not (package / "results").exists() and not (package / "data" / "results").exists()


def test_a_fresh_install_serves_the_app(fresh: Path, tmp_path: Path) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = subprocess.Popen(
        [str(fresh / "bin" / "forage"), "app", "--port", str(port), "--host", "127.0.0.1"],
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


def test_a_read_only_install_caches_compiled_code_per_user(wheel: Path, tmp_path: Path) -> None:
    venv = fresh_venv(wheel, tmp_path)
    package = installed_package(venv)
    folders = [package, *(p for p in package.rglob("*") if p.is_dir())]
    for folder in folders:
        folder.chmod(0o555)
    home = tmp_path / "home"
    home.mkdir()
    env = {"PATH": os.environ["PATH"], "HOME": str(home), "XDG_CACHE_HOME": str(home / "cache")}
    probe = (
        "from swarm_forage.model.kernel import KernelSet\n"
        "from swarm_forage.model.scenario import ForagingScenario\n"
        "import swarm_forage.model.jit as jit\n"
        "run = KernelSet(ForagingScenario(policy='greedy', runs=2, steps_per_run=200), 1)\n"
        "rows = sum(len(r) for r, _ in run.chunks())\n"
        "stats = run.advance.stats\n"
        "print(jit.cache_dir(), rows, sum(stats.cache_hits.values()),"
        " sum(stats.cache_misses.values()))\n"
    )
    command = [*without_write_override(), str(venv / "bin" / "python"), "-c", probe]
    try:
        first = run(command, env=env, cwd="/").stdout.split()
        second = run(command, env=env, cwd="/").stdout.split()
    finally:
        for folder in folders:
            folder.chmod(0o755)
    cache = home / "cache" / "swarm-forage" / "numba"
    assert first[0] == str(cache) == second[0]
    assert first[1] == second[1] == "2"
    assert (first[2], first[3]) == ("0", "1")  # compiled, and written to the user's cache
    assert (second[2], second[3]) == ("1", "0")  # the second process starts warm
    assert any(cache.rglob("*.nbi"))
    assert not any(package.rglob("*.nbi")), "nothing may be written into the installed package"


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
