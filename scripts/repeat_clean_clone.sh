#!/usr/bin/env bash
# Run the README's test command on N fresh clones, each with fresh Hypothesis seeds and
# an empty example database and numba cache; one line per run (pass/fail) in the log.
#
#   scripts/repeat_clean_clone.sh [N]            # N full runs (default 20) of main
#
# Environment (all optional):
#   REPO     what to clone (default: this checkout's repository)
#   BRANCH   branch to clone (default: main)
#   TESTS    pytest arguments instead of the whole suite, e.g. "tests/test_dynamics.py"
#            (then the command is `python -m pytest $TESTS`; the install step still runs
#            unless INSTALL=0)
#   INSTALL  1 (default): a fresh venv for this loop, and every run runs the README's
#            command verbatim, `python -m pip install -e ".[test]" && python -m pytest`,
#            which points the editable install at that run's clone.  0: no install; the
#            current python runs the clone's sources through PYTHONPATH (quick repeats
#            with an environment that already has the dependencies).
#   LOG      log file (default: repeat_clean_clone.log in the current directory)
#   TAG      prefix of the run numbers in the log (two loops into one log: TAG=b)
#   WORKDIR  where clones go (default: a fresh mktemp -d; every clone is removed after
#            its run)
#   OUTDIR   where each run's pytest output is kept (default: beside the log,
#            LOG without .log + .runs/)
#
# Each run gets HYPOTHESIS_PROFILE=dev (random examples, tests/conftest.py), a seed drawn
# here and passed through PYTEST_ADDOPTS=--hypothesis-seed=SEED (so the README command
# stays verbatim and a failure can be replayed with that seed), a clone with no
# .hypothesis/ database and an empty NUMBA_CACHE_DIR.
set -uo pipefail

# Everything runs inside main(), which bash parses completely before it starts: editing
# this file while a loop runs cannot change what the loop does.
main() {
    local N=${1:-20}
    HERE=$(cd "$(dirname "$0")/.." && pwd)
    REPO=${REPO:-$(git -C "$HERE" rev-parse --path-format=absolute --git-common-dir)}
    BRANCH=${BRANCH:-main}
    TESTS=${TESTS:-}
    INSTALL=${INSTALL:-1}
    LOG=${LOG:-$PWD/repeat_clean_clone.log}
    WORKDIR=${WORKDIR:-$(mktemp -d)}
    OUTDIR=${OUTDIR:-"${LOG%.log}.runs"}
    mkdir -p "$WORKDIR" "$OUTDIR"
    PY=${PYTHON:-python3}

    if [ "$INSTALL" = 1 ]; then
        "$PY" -m venv "$WORKDIR/venv"
        # shellcheck disable=SC1091
        source "$WORKDIR/venv/bin/activate"
        python -m pip install -q --upgrade pip
    fi

    echo "# $(date -u +%FT%TZ) N=$N repo=$REPO branch=$BRANCH tests=${TESTS:-<all>} install=$INSTALL" >> "$LOG"
    pass=0
    fail=0
    for i in $(seq 1 "$N"); do
        clone="$WORKDIR/clone-$i"
        rm -rf "$clone"
        if ! git clone -q --branch "$BRANCH" "$REPO" "$clone"; then
            echo "run ${TAG:-}$i CLONE-FAILED" >> "$LOG"
            fail=$((fail + 1))
            continue
        fi
        commit=$(git -C "$clone" rev-parse --short HEAD)
        seed=$(od -An -N4 -tu4 /dev/urandom | tr -d ' ')
        out="$OUTDIR/run-$i.txt"
        t0=$(date +%s)
        (
            cd "$clone" || exit 99
            export HYPOTHESIS_PROFILE=dev
            export PYTEST_ADDOPTS="--hypothesis-seed=$seed"
            export NUMBA_CACHE_DIR="$clone/.numba-cache"
            export MPLBACKEND=Agg
            if [ "$INSTALL" = 1 ]; then
                export PIP_CONSTRAINT="$clone/constraints.txt"
                if [ -z "$TESTS" ]; then
                    # The README's test command, verbatim:
                    python -m pip install -e ".[test]" && python -m pytest
                else
                    # shellcheck disable=SC2086
                    python -m pip install -e ".[test]" && python -m pytest $TESTS
                fi
            else
                export PYTHONPATH="$clone/src"
                # shellcheck disable=SC2086
                "$PY" -m pytest ${TESTS:-}
            fi
        ) > "$out" 2>&1
        rc=$?
        dt=$(( $(date +%s) - t0 ))
        summary=$(grep -E "^=+ .*(passed|failed|error).* =+$" "$out" | tail -1 | tr -d '=' | sed 's/^ *//;s/ *$//')
        if [ "$rc" = 0 ]; then
            pass=$((pass + 1))
            verdict=PASS
        else
            fail=$((fail + 1))
            verdict=FAIL
        fi
        echo "run ${TAG:-}$i $verdict rc=$rc commit=$commit hypothesis_seed=$seed ${dt}s | $summary" >> "$LOG"
        rm -rf "$clone"
    done
    echo "# total${TAG:+ (loop $TAG)}: $pass passed, $fail failed of $N" >> "$LOG"
    [ "$fail" = 0 ]
}

main "$@"
exit $?
