"""Recheck a mutation sample's survivors against the whole of `make test`'s pytest run.

    python tools/mutation_recheck.py COMMIT DIR/session-60-36.sqlite [JOB_ID ...]

A sample's mutant runs only the tests `tools/mutation.toml` maps to its module (for speed), so
a survivor may still be killed by a test `make test` runs outside that group. This applies each
survivor (those named, or every survivor that changes more than annotations) in turn to a git
worktree of COMMIT, the tree the sample ran on, installed there by `make venv`, and runs the
suite there as `make test` does (`-n auto --dist loadgroup --warm-kernels`, compiled), stopping
at the first failure. The pristine suite runs first and must pass, or nothing is rechecked: a
failure of the tree itself would count as a kill. The verdicts go to
DIR/recheck-<session>.json, which a rerun resumes and `mutation.py report` reads (killed by
`make test`, and the first test that failed).

Local only, like `make mutation`: a survivor costs a whole suite run (about 5 minutes here).
The worktree stays in DIR for the next recheck; `git worktree remove` it when done.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import sqlite3
import subprocess
import sys
import time
from pathlib import Path
from typing import NoReturn

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))
from mutation import ANNOTATION  # noqa: E402  (what mutation.py's test prints for such a mutant)

SUITE = ["-m", "pytest", "-x", "-q", "-rf", "-p", "no:cacheprovider"]
SUITE += ["-n", "auto", "--dist", "loadgroup", "--warm-kernels"]


def survivors(session: Path) -> list[dict]:
    """The session's survivors that change more than annotations: job, module, row and diff."""
    with sqlite3.connect(session) as db:
        rows = db.execute(
            "SELECT s.job_id, s.module_path, s.start_pos_row, r.diff, r.output "
            "FROM mutation_specs s JOIN work_results r ON r.job_id = s.job_id "
            "WHERE r.test_outcome = 'SURVIVED' ORDER BY s.module_path, s.start_pos_row"
        ).fetchall()
    return [
        {"job": job, "module": module, "row": row, "diff": diff}
        for job, module, row, diff, output in rows
        if not (output and ANNOTATION in output)
    ]


def as_patch(diff: str, tree: Path) -> tuple[str, Path]:
    """cosmic-ray's diff as a patch `git apply` takes in ``tree``, and the file it changes: the
    package's paths go through its links (swarm_forage/model -> model), which git will not."""
    text = diff.split("\n", 1)[1] if diff.startswith("--- mutation diff ---") else diff
    name = re.search(r"^--- a/(\S+)$", text, re.M)
    if name is None:
        raise ValueError("not a unified diff of one file")
    real = (tree / name.group(1)).resolve().relative_to(tree.resolve())
    text = re.sub(r"^(---|\+\+\+) ([ab])/\S+$", rf"\1 \2/{real}", text, flags=re.M)
    return (text if text.endswith("\n") else text + "\n"), tree / real


def refuse(problem: str) -> NoReturn:
    """One line naming the problem, exit code 2 (as the project's own commands)."""
    print(f"error: {problem}", file=sys.stderr)
    sys.exit(2)


def first_failure(output: str) -> str | None:
    found = re.search(r"^FAILED (\S+)", output, re.M)
    return found.group(1) if found else None


def run_suite(tree: Path) -> tuple[int, str]:
    """`make test`'s pytest run in ``tree``, with the tree's own venv: exit code, output. (Not
    this venv with the tree on PYTHONPATH: the tests' fresh installs would inherit it.)"""
    drop = ("NUMBA_", "MUTATION_", "PYTHONPATH", "VIRTUAL_ENV")
    env = {k: v for k, v in os.environ.items() if not k.startswith(drop)}
    python = tree / ".venv" / "bin" / "python"
    done = subprocess.run([python, *SUITE], cwd=tree, env=env, capture_output=True, text=True)
    return done.returncode, done.stdout + done.stderr


def recheck(commit: str, session: Path, jobs: list[str]) -> int:
    found = subprocess.run(
        ["git", "-C", ROOT, "rev-parse", "--verify", "--quiet", f"{commit}^{{commit}}"],
        capture_output=True,
        text=True,
    )
    if found.returncode:
        refuse(f"{commit!r} is not a commit of {ROOT}")
    if not session.is_file():
        refuse(f"no mutation session {session}")
    commit = found.stdout.strip()
    out = session.with_name(f"recheck-{session.stem}.json")
    state = json.loads(out.read_text()) if out.exists() else {"commit": commit, "jobs": {}}
    if state["commit"] != commit:
        refuse(f"{out.name} rechecked {state['commit']}, not {commit}")
    todo = [s for s in survivors(session) if not jobs or s["job"] in jobs]
    todo = [s for s in todo if s["job"] not in state["jobs"]]
    if not todo:
        print(f"nothing left to recheck ({out})")
        return 0
    tree = session.parent / f"recheck-{commit[:12]}"
    if not tree.exists():
        subprocess.run(["git", "-C", ROOT, "worktree", "add", "--detach", tree, commit], check=True)
    if not (tree / ".venv" / ".installed").exists():  # make test's install, in the tree
        subprocess.run(["make", "-C", tree, "venv"], check=True)
    if not state.get("pristine"):
        print(f"the pristine suite at {commit[:12]} ...", flush=True)
        code, output = run_suite(tree)
        if code != 0:
            print(output[-3000:])
            refuse(f"the pristine suite at {commit} fails (exit {code}): nothing rechecked")
        state["pristine"] = "passed"
        out.write_text(json.dumps(state, indent=1))
    for k, mutant in enumerate(todo, 1):
        patch, target = as_patch(mutant["diff"], tree)
        pristine = session.parent / "pristine" / mutant["module"]
        if pristine.exists() and pristine.read_bytes() != target.read_bytes():
            refuse(f"{mutant['module']} at {commit[:12]} is not the one the sample mutated")
        kept = target.with_name(target.name + ".recheck")
        shutil.copy2(target, kept)  # copy2 keeps the time stamp: numba's cache stays valid
        start = time.monotonic()
        try:
            subprocess.run(["git", "apply", "-"], cwd=tree, input=patch, text=True, check=True)
            code, output = run_suite(tree)
        finally:
            shutil.copy2(kept, target)
            kept.unlink()
        verdict = {0: "survived", 1: "killed"}.get(code, f"error (exit {code})")
        state["jobs"][mutant["job"]] = {
            "module": mutant["module"],
            "row": mutant["row"],
            "outcome": verdict,
            "first_failure": first_failure(output) if code == 1 else None,
            "seconds": round(time.monotonic() - start),
        }
        out.write_text(json.dumps(state, indent=1))
        where = f" by {state['jobs'][mutant['job']]['first_failure']}" if code == 1 else ""
        print(f"[{k}/{len(todo)}] {mutant['module']}:{mutant['row']} {verdict}{where}", flush=True)
    return 0


if __name__ == "__main__":
    if len(sys.argv) < 3:
        sys.exit(__doc__.split("\n\n")[1])
    sys.exit(recheck(sys.argv[1], Path(sys.argv[2]).resolve(), sys.argv[3:]))
