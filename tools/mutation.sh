#!/usr/bin/env bash
# Mutation testing (cosmic-ray) of the rulebook and policies, on a copy of the package laid out
# as installed (swarm_forage/model, swarm_forage/agents, ...), so that mutants never touch the
# work tree. The copy is swarm_forage/ read through its links (cp -L), as a build reads it: every
# subpackage, once. Usage: tools/mutation.sh [WORKDIR]  (default: a fresh temporary folder).
# Prints cosmic-ray's report; the session (WORKDIR/session.sqlite) can be resumed by rerunning
# `cosmic-ray exec` there.
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
PY="${PYTHON:-$ROOT/.venv/bin/python}"
WORK="${1:-$(mktemp -d -t forage-mutation-XXXX)}"
"$PY" -m pip show cosmic-ray >/dev/null 2>&1 || "$PY" -m pip install --quiet 'cosmic-ray>=8.3'
rm -rf "${WORK:?}/swarm_forage" && cp -rL "$ROOT/swarm_forage" "$WORK/swarm_forage"
rm -rf "${WORK:?}/tests" && cp -r "$ROOT/tests" "$WORK/tests"
find "$WORK" -name __pycache__ -type d -prune -exec rm -rf {} +
cp "$ROOT/pyproject.toml" "$ROOT/tools/mutation.toml" "$WORK/"
cd "$WORK"
export PYTHONPATH="$WORK" NUMBA_DISABLE_JIT=1 PATH="$(dirname "$PY"):$PATH"
python -c "import swarm_forage.model.rules as r, sys; sys.exit(not r.__file__.startswith('$WORK'))" \
  || { echo "error: the copy in $WORK does not shadow the installed package" >&2; exit 2; }
python -m pytest -q -x -p no:cacheprovider tests/test_rules_direct.py tests/test_rules.py tests/test_policies.py
if [ ! -f session.sqlite ]; then
  cosmic-ray init mutation.toml session.sqlite
  if [ -n "${SAMPLE:-}" ]; then  # a seeded random sample of the mutants: an estimate in minutes
    python - "$SAMPLE" <<'PY'
import random, sqlite3, sys
db = sqlite3.connect("session.sqlite")
jobs = sorted(r[0] for r in db.execute("SELECT job_id FROM work_items"))
keep = set(random.Random(2013).sample(jobs, min(int(sys.argv[1]), len(jobs))))
drop = [(j,) for j in jobs if j not in keep]
db.executemany("DELETE FROM mutation_specs WHERE job_id = ?", drop)
db.executemany("DELETE FROM work_items WHERE job_id = ?", drop)
db.commit()
print(f"kept a sample of {len(keep)} of {len(jobs)} mutants")
PY
  fi
fi
cosmic-ray exec mutation.toml session.sqlite
cr-report session.sqlite --show-pending | tail -n 5
echo "session: $WORK/session.sqlite (cr-report, cr-html)"
