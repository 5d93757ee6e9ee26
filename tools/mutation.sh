#!/usr/bin/env bash
# Mutation testing (cosmic-ray) of every package: the rulebook and policies, experiments/, envs/,
# visualization/ and the CLI, on a copy of the package laid out as installed
# (swarm_forage/model, swarm_forage/agents, ...), so that mutants never touch the work tree. The
# copy is swarm_forage/ read through its links (cp -L), as a build reads it: every subpackage,
# once. Each mutant runs only the tests tools/mutation.toml maps to its module (tools/mutation.py).
# Usage: [SAMPLE=N] [SEED=S] tools/mutation.sh [WORKDIR]  (default: a fresh temporary folder).
# SAMPLE keeps a random sample of N mutants drawn from all packages alike, seeded by SEED (2013).
# Prints the kill rate per package and every survivor's diff. The session
# (WORKDIR/session-<SAMPLE>-<SEED>.sqlite, or session-all.sqlite) resumes when rerun; another
# SAMPLE or SEED on the same WORKDIR starts a new one on a fresh copy, with numba's cache warm.
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
PY="${PYTHON:-$ROOT/.venv/bin/python}"
WORK="${1:-$(mktemp -d -t forage-mutation-XXXX)}"
"$PY" -m pip show cosmic-ray >/dev/null 2>&1 || "$PY" -m pip install --quiet 'cosmic-ray>=8.3'
SESSION="session-${SAMPLE:-all}${SAMPLE:+-${SEED:-2013}}.sqlite"
mkdir -p "$WORK"
if [ ! -f "$WORK/$SESSION" ]; then  # a new session on a fresh copy (a resumed one keeps its own)
  # -p keeps the sources' timestamps, so numba's cache ($WORK/numba) stays valid across copies
  rm -rf "${WORK:?}/swarm_forage" && cp -rLp "$ROOT/swarm_forage" "$WORK/swarm_forage"
  rm -rf "${WORK:?}/tests" && cp -rp "$ROOT/tests" "$WORK/tests"
  find "$WORK/swarm_forage" "$WORK/tests" -name __pycache__ -type d -prune -exec rm -rf {} +
fi
cp "$ROOT/pyproject.toml" "$ROOT/README.md" "$ROOT/tools/mutation.toml" "$ROOT/tools/mutation.py" "$WORK/"
cd "$WORK"
export PYTHONPATH="$WORK" NUMBA_CACHE_DIR="$WORK/numba" PATH="$(dirname "$PY"):$PATH"
export MUTATION_SESSION="$SESSION"
python -c "import swarm_forage.model.rules as r, sys; sys.exit(not r.__file__.startswith('$WORK'))" \
  || { echo "error: the copy in $WORK does not shadow the installed package" >&2; exit 2; }
if [ ! -f "$SESSION" ]; then
  # every mutant of these sources, listed once (cosmic-ray init takes minutes) for every sample
  DIGEST="$(python mutation.py digest)"
  [ -f "all-$DIGEST.sqlite" ] || { cosmic-ray init mutation.toml all.tmp && mv all.tmp "all-$DIGEST.sqlite"; }
  cp "all-$DIGEST.sqlite" "$SESSION.tmp"
  if [ -n "${SAMPLE:-}" ]; then  # a seeded random sample of the mutants: an estimate in minutes
    MUTATION_SESSION="$SESSION.tmp" python mutation.py sample "$SAMPLE" "${SEED:-2013}"
  fi
  MUTATION_SESSION="$SESSION.tmp" python mutation.py baseline || { rm "$SESSION.tmp"; exit 2; }
  mv "$SESSION.tmp" "$SESSION"
fi
cosmic-ray exec mutation.toml "$SESSION"
python mutation.py report
echo "session: $WORK/$SESSION (cr-report, cr-html)"
