#!/usr/bin/env bash
# Mutation testing of one module of riskdesign's numerical layers (issue 16).
#
# Usage:
#     tools/mutation.sh [MODULE]          # default: riskdesign/kernel/core.py
#     tools/mutation.sh riskdesign/model/covariance.py
#     MUTATION_RESUME=1 tools/mutation.sh riskdesign/risk/limits.py   # continue an interrupted session
#     MUTATION_RESUME=1 MUTATION_RERUN_SURVIVORS=1 tools/mutation.sh MODULE
#         # after adding tests: copy tests/test_strength_*.py into the session's tree again and run
#         # only the survivors again, with only the files of the config's `# rerun-tests:` line (the
#         # new strength tests).  Exact while the module and the old tests are unchanged: a killed
#         # mutant stays killed when tests are added, and a survivor of the full command that also
#         # survives the new tests survives their union.
#     tools/mutation.sh --list            # the modules that have a config
#     MUTATION_CONFIG=risk_limits_fm tools/mutation.sh riskdesign/risk/limits.py
#         # another config (and session, results file) of the same module: tools/cosmic-ray/<name>.toml
#     MUTATION_ROOT=/path/to/checkout bash /tmp/copy-of-mutation.sh MODULE  # run a copy of this script
#         # (bash reads a script while running it: do not edit tools/mutation.sh during a run)
#
# What it does:
#   * tools/cosmic-ray/<layer>_<name>.toml (e.g. kernel_core.toml) says which tests cover the
#     module (a fast subset: `-x -q -p no:cacheprovider`, chosen files / -k) and, for big modules,
#     which line ranges are mutated; tools/cosmic-ray/operators.toml is the shared operator set.
#   * The tree (riskdesign/, tests/, conftest.py, pyproject.toml) is copied to a private folder
#     ($MUTATION_WORKDIR, default /tmp/riskdesign-mutation-$USER/<slug>) and cosmic-ray mutates
#     the file THERE, never in the working tree (other people run tests on it), with
#     PYTHONPATH pointing at the copy (checked before the run).
#   * cosmic-ray (8.x) writes each mutant to disk and runs a FRESH pytest process per mutant,
#     so JAX's per-function jit caches cannot serve the unmutated code; the root conftest.py gives
#     every pytest process its own new persistent compilation cache, and JAX_COMPILATION_CACHE_DIR
#     is unset here so that no shared cache is used either.
#   * One worker, under `nice -n 19` (the machine is shared).
#   * The summary (mutants, killed, survived, timeouts, equivalent, score = killed /
#     (run - equivalent), and every survivor with the line to add to EQUIVALENT.md if it is
#     equivalent) goes to stdout and to tools/mutation-results/<slug>.txt.
#     Survivors listed in tools/mutation-results/EQUIVALENT.md count as equivalent.
#
# Requirements: `pip install cosmic-ray` (8.x) in the venv. Not part of the default CI run (slow:
# one pytest process per mutant, 5-40 s each).
set -euo pipefail

ROOT="${MUTATION_ROOT:-$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)}"
CONFIGS="$ROOT/tools/cosmic-ray"
RESULTS="$ROOT/tools/mutation-results"

if [[ "${1:-}" == "--list" ]]; then
    for cfg in "$CONFIGS"/*.toml; do
        [[ "$(basename "$cfg")" == operators.toml ]] && continue
        sed -n 's/^module-path = "\(.*\)"/\1/p' "$cfg"
    done
    exit 0
fi

MODULE="${1:-riskdesign/kernel/core.py}"
MODULE="${MODULE#./}"
SLUG="$(echo "${MODULE#riskdesign/}" | sed 's/\.py$//; s#/#_#g')"
# a second config of the same module (e.g. risk_limits_fm for f_m's minimisation in risk/limits.py)
SLUG="${MUTATION_CONFIG:-$SLUG}"
CONFIG="$CONFIGS/$SLUG.toml"
[[ -f "$CONFIG" ]] || { echo "no config $CONFIG for $MODULE (see tools/mutation.sh --list)" >&2; exit 2; }
[[ -f "$ROOT/$MODULE" ]] || { echo "no module $ROOT/$MODULE" >&2; exit 2; }

WORK="${MUTATION_WORKDIR:-${TMPDIR:-/tmp}/riskdesign-mutation-$(id -un)}/$SLUG"
SESSION="$WORK/session.sqlite"
mkdir -p "$RESULTS"

if [[ "${MUTATION_RESUME:-0}" != 1 || ! -f "$SESSION" ]]; then
    rm -rf "$WORK"
    mkdir -p "$WORK"
    # a private copy of what the tests need (no .git, no caches)
    tar -C "$ROOT" --exclude='__pycache__' --exclude='*.pyc' -cf - riskdesign tests conftest.py pyproject.toml \
        | tar -C "$WORK" -xf -
    cat "$CONFIG" "$CONFIGS/operators.toml" > "$WORK/cosmic-ray.toml"
fi

cd "$WORK"
if [[ "${MUTATION_RESUME:-0}" == 1 ]]; then
    cmp -s "$ROOT/$MODULE" "$WORK/$MODULE" || { echo "$MODULE changed since the session began: start again without MUTATION_RESUME" >&2; exit 4; }
    cp "$ROOT"/tests/test_strength_*.py "$WORK/tests/" 2>/dev/null || true
    if [[ "${MUTATION_RERUN_SURVIVORS:-0}" == 1 ]]; then
        python - "$SESSION" <<'PY'
import sqlite3, sys
con = sqlite3.connect(sys.argv[1])
n = con.execute("DELETE FROM work_results WHERE lower(test_outcome) = 'survived'").rowcount
con.commit()
print(f"{n} survivors to run again")
PY
    fi
fi
export PYTHONPATH="$WORK${PYTHONPATH:+:$PYTHONPATH}"
export PYTHONDONTWRITEBYTECODE=1
unset JAX_COMPILATION_CACHE_DIR
found="$(python -c 'import riskdesign, os; print(os.path.realpath(riskdesign.__file__))')"
[[ "$found" == "$WORK/riskdesign/__init__.py" ]] || { echo "riskdesign imported from $found, not the copy" >&2; exit 3; }

if [[ "${MUTATION_RESUME:-0}" != 1 || ! -f "$SESSION" ]]; then
    nice -n 19 cosmic-ray init cosmic-ray.toml "$SESSION"
    cr-filter-operators "$SESSION" cosmic-ray.toml
    if grep -q '^\[cosmic-ray.filters.line-filter\]' cosmic-ray.toml; then
        cr-filter-lines --config cosmic-ray.toml "$SESSION"
    fi
    cr-filter-pragma "$SESSION"
    # the unmutated tree must pass the chosen tests, otherwise every mutant reads as killed
    nice -n 19 cosmic-ray baseline cosmic-ray.toml
fi
RUN_CONFIG=cosmic-ray.toml
if [[ "${MUTATION_RESUME:-0}" == 1 && "${MUTATION_RERUN_SURVIVORS:-0}" == 1 ]]; then
    rerun="$(sed -n 's/^# rerun-tests: *//p' "$CONFIG")"
    [[ -n "$rerun" ]] || { echo "no '# rerun-tests:' line in $CONFIG" >&2; exit 2; }
    sed "s#^test-command = .*#test-command = \"python -m pytest -x -q -p no:cacheprovider $rerun\"#" cosmic-ray.toml \
        > cosmic-ray-rerun.toml
    RUN_CONFIG=cosmic-ray-rerun.toml
fi
nice -n 19 cosmic-ray exec "$RUN_CONFIG" "$SESSION"
python "$ROOT/tools/mutation_summary.py" "$SESSION" "$MODULE" "$RESULTS/EQUIVALENT.md" "$RESULTS/$SLUG.txt"
