#!/usr/bin/env bash
# ci/slurm-test.sh: runs the Slurm scripts of docs/cluster.md on a one-node Slurm cluster started on
# this machine, and checks that they give what the same grid and study give without Slurm.
#
#   1. installs Slurm and munge from Debian's packages (skipped when installed),
#   2. builds xtask and quadpinn as `cargo test --workspace --release` does (a no-op after ci/test's
#      tests: with the dev-dependencies' features a plain `cargo build` would rebuild them),
#   3. starts munged, slurmctld and slurmd (localhost, this machine's CPUs) in a scratch directory,
#   4. extracts ablate.sbatch, report.sbatch and robust.sbatch (and the tiny grid's submission
#      commands) from docs/cluster.md, so that the page is what is tested,
#   5. grid: the tiny grid of xtask/tests/cli.rs in 3 array tasks of 1 CPU and the report after
#      them (afterok), compared with the same grid run and reported without Slurm;
#   6. grid, killed: one task cancelled after its first runs, resubmitted alone as the docs say,
#      compared again;
#   7. study: the tiny study of tests/cli.rs through robust.sbatch, then one killed and resubmitted,
#      each compared with a run without Slurm;
#   8. shuts the daemons down (trap) and prints how long each phase took.
#
# Run as root from anywhere on a Debian 12 (bookworm) machine, no systemd needed:
#     bash ci/slurm-test.sh
# Environment: SLURM_TEST_PORT (slurmctld's port, default 16817; slurmd uses the next one),
# SLURM_TEST_TIMEOUT (seconds to wait for a job, default 300), SLURM_TEST_KEEP=1 (keep the scratch
# directory; it is always kept after a failure). Exits non-zero, saying why, on any failure or
# difference.
set -euo pipefail

REPO=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
DOC=$REPO/docs/cluster.md
PORT=${SLURM_TEST_PORT:-16817}
TIMEOUT=${SLURM_TEST_TIMEOUT:-300}
KEEP=${SLURM_TEST_KEEP:-0}
T0=$(date +%s.%N)

# The phases' code: ci/slurm/lib.sh (helpers), ci/slurm/cluster.sh (packages, build, daemons),
# ci/slurm/tool.py (extraction from the page, tiny configs, comparisons; tested by
# ci/slurm/test_tool.py). This file runs the phases in order.
# shellcheck source=ci/slurm/lib.sh
source "$REPO/ci/slurm/lib.sh"
# shellcheck source=ci/slurm/cluster.sh
source "$REPO/ci/slurm/cluster.sh"
trap cleanup EXIT
trap 'exit 130' INT TERM

[ "$(id -u)" -eq 0 ] || die "run as root (slurmd runs jobs as their user, and packages may need installing)"
[ -f "$DOC" ] || die "$DOC not found"

install_packages
build_binaries
start_cluster

# ---------------------------------------------------------------------------------------------
# 4. The scripts from docs/cluster.md, and helpers for the phases below: a python3 tool (the
#    extraction from the docs, the tiny configs, the comparisons), a submit directory, waiting for
#    jobs and checking how they ended.
# ---------------------------------------------------------------------------------------------
phase_start "scripts from docs/cluster.md"
TOOL=$REPO/ci/slurm/tool.py
PYTHON=$(python3 -c 'import sys; print(sys.executable)') # the interpreter itself, not a (slow) pyenv shim
tool() { "$PYTHON" "$TOOL" "$@"; }
# The tool's own tests first: a comparison that cannot fail would pass any Slurm run.
"$PYTHON" -m unittest discover -s "$REPO/ci/slurm" >"$WORK/log/tool-tests.log" 2>&1 ||
    die "ci/slurm/test_tool.py fails: $(tail -n 20 "$WORK/log/tool-tests.log")"
say "ci/slurm/tool.py: $(grep -o 'Ran [0-9]* tests' "$WORK/log/tool-tests.log") OK"

# The documented scripts, taken from the page, and what the page says around them.
mkdir -p "$WORK/scripts"
for s in ablate.sbatch report.sbatch robust.sbatch; do
    tool script "$DOC" "$s" >"$WORK/scripts/$s" || die "cannot extract $s from docs/cluster.md"
done
grep -q 'mkdir -p logs' "$DOC" || die "docs/cluster.md does not say 'mkdir -p logs' (Slurm does not create --output's directory)"
# shellcheck disable=SC2016 # literal $ARRAY, as the docs write it
grep -q -- '--dependency=afterok:\$ARRAY report.sbatch' "$DOC" || die "docs/cluster.md does not submit the report with --dependency=afterok"
grep -q -- '--resume' "$WORK/scripts/ablate.sbatch" || die "ablate.sbatch does not pass --resume"
grep -q -- '--resume' "$WORK/scripts/robust.sbatch" || die "robust.sbatch does not pass --resume"
TINY_SUBMIT=$(tool block "$DOC" 'ablate.sbatch --grid tiny.toml') || die "no tiny-grid submission block in docs/cluster.md"
# shellcheck disable=SC2016 # literal $REPORT
RESUBMIT=$(tool block "$DOC" 'scancel $REPORT') || die "no resubmission block in docs/cluster.md"
tool tiny-grid "$REPO" >"$WORK/tiny.toml" || die "cannot derive the tiny grid"
tool tiny-study "$REPO" >"$WORK/study.toml" || die "cannot derive the tiny study"
say "extracted ablate.sbatch, report.sbatch, robust.sbatch and 2 submission blocks; wrote tiny.toml and study.toml"
phase_end

# ---------------------------------------------------------------------------------------------
# 5. The grid: the docs' tiny-grid submission, verbatim (3 array tasks of 1 CPU, the report
#    afterok), against the same grid run and reported without Slurm.
# ---------------------------------------------------------------------------------------------
phase_start "grid (3 tasks + report)"
GRID_ARGS=(--seeds 1 --epochs 3) # what the docs' tiny-grid block passes
grep -q -- "--grid tiny.toml ${GRID_ARGS[*]})" <<<"$TINY_SUBMIT" || die "the docs' tiny-grid block no longer passes ${GRID_ARGS[*]}"
local_grid "$WORK/local-grid" "${GRID_ARGS[@]}"
say "local reference: $(count "$WORK/local-grid/runs" '*.json') runs (xtask ablate --jobs 2, xtask report)"
cd "$(submit_dir grid)"
ARRAY="" REPORT=""
say "submitting docs/cluster.md's block: $(echo "$TINY_SUBMIT" | tr '\n' ';')"
eval "$TINY_SUBMIT"
is_job_id "$ARRAY" "the array" && is_job_id "$REPORT" "the report"
wait_gone "$ARRAY,$REPORT"
expect_states "$ARRAY" "1 COMPLETED 2 COMPLETED 3 COMPLETED"
expect_states "$REPORT" "- COMPLETED"
for k in 1 2 3; do
    grep -q "^shard $k/3 of tiny.toml" "logs/ablate-$ARRAY-$k.log" || die "task $k did not run shard $k/3: $(head -n 3 "logs/ablate-$ARRAY-$k.log")"
done
grep -q '15 of 15 runs found' results/ablation/report/tables.md || die "the report does not find the 15 runs"
say "array $ARRAY: shards 1/3, 2/3, 3/3 completed; report $REPORT completed"
tool compare-grid "$WORK/local-grid" "$WORK/local-grid-report" results/ablation/shard-{1,2,3} results/ablation/report ||
    die "the grid under Slurm differs from the grid without Slurm"
phase_end

# ---------------------------------------------------------------------------------------------
# 6. A killed task: the same array (on a grid with longer trainings, so that a task is still
#    running after its first runs), task 2 cancelled once it has written its first run; the
#    report then waits for ever (afterok). As the docs say: cancel the report, resubmit the task
#    alone with the same options, the report after it.
# ---------------------------------------------------------------------------------------------
phase_start "grid, task killed and resubmitted"
# At 3 epochs a task ends within a second, before scancel could reach it mid-way; at 100,000 the
# trained units take about a second each (the diverging ones still stop within a few epochs).
KILL_ARGS=(--grid tiny.toml --seeds 1 --epochs 100000)
local_grid "$WORK/local-grid-kill" "${KILL_ARGS[@]:2}"
cd "$(submit_dir grid-kill)"
ARRAY=$(submit --array=1-3 --cpus-per-task=1 ablate.sbatch "${KILL_ARGS[@]}")
REPORT=$(submit --dependency=afterok:"$ARRAY" report.sbatch)
wait_files results/ablation/shard-2/runs '*.json' 1
scancel "${ARRAY}_2"
say "array $ARRAY: task 2 cancelled after its first run record"
wait_gone "$ARRAY"
expect_states "$ARRAY" "1 COMPLETED 2 CANCELLED 3 COMPLETED"
KEPT=$(count results/ablation/shard-2/runs '*.json')
SHARD_RUNS=$(grep -o '[0-9]* runs on' "logs/ablate-$ARRAY-2.log" | awk '{ print $1 }')
[ -n "$SHARD_RUNS" ] || die "task 2's log does not say how many runs it has: $(head -n 3 "logs/ablate-$ARRAY-2.log")"
[ "$KEPT" -lt "$SHARD_RUNS" ] ||
    die "task 2 finished its $SHARD_RUNS runs before it was cancelled: nothing was killed (a faster machine? raise --epochs in KILL_ARGS)"
say "task 2 left $KEPT of its $SHARD_RUNS run records"
for _ in $(seq 50); do
    reason=$(squeue -h -j "$REPORT" -o %r 2>/dev/null || true)
    [ "$reason" = DependencyNeverSatisfied ] && break
    sleep 0.2
done
[ "$reason" = DependencyNeverSatisfied ] || die "report job $REPORT: reason '$reason', expected DependencyNeverSatisfied"
say "report $REPORT pending: $reason"
# The docs' resubmission block, for task 2 with the options of the first submission.
BLOCK=${RESUBMIT//--array=7 ablate.sbatch/--array=2 --cpus-per-task=1 ablate.sbatch ${KILL_ARGS[*]}}
[ "$BLOCK" != "$RESUBMIT" ] || die "the docs' resubmission block no longer has '--array=7 ablate.sbatch'"
say "submitting docs/cluster.md's block: $(echo "$BLOCK" | tr '\n' ';')"
OLD_REPORT=$REPORT
eval "$BLOCK"
is_job_id "$ARRAY" "the resubmitted task" && is_job_id "$REPORT" "the report"
wait_gone "$ARRAY,$REPORT"
expect_states "$OLD_REPORT" "- CANCELLED"
expect_states "$ARRAY" "2 COMPLETED"
expect_states "$REPORT" "- COMPLETED"
grep -q "^shard 2/3 of tiny.toml: .*($KEPT finished runs kept)" "logs/ablate-$ARRAY-2.log" ||
    die "the resubmitted task did not resume shard 2/3 keeping $KEPT runs: $(head -n 1 "logs/ablate-$ARRAY-2.log")"
say "task 2 resubmitted as $ARRAY: shard 2/3 resumed with $KEPT runs kept; report $REPORT completed"
tool compare-grid "$WORK/local-grid-kill" "$WORK/local-grid-kill-report" results/ablation/shard-{1,2,3} results/ablation/report ||
    die "the killed and resubmitted grid differs from the grid without Slurm"
phase_end

# ---------------------------------------------------------------------------------------------
# 7. The study: robust.sbatch on the tiny study (2 CPUs, if there are), against the study run without Slurm
#    (--jobs 1); then one killed after its first flights (1 CPU, more seeds so that it runs
#    longer), resubmitted with the same command, against its own run without Slurm.
# ---------------------------------------------------------------------------------------------
phase_start "study (1 job)"
local_study "$WORK/local-study" --jobs 1
cd "$(submit_dir study)"
STUDY_CPUS=$((CPUS >= 2 ? 2 : 1))
JOB=$(submit --cpus-per-task="$STUDY_CPUS" robust.sbatch study.toml)
wait_gone "$JOB"
expect_states "$JOB" "- COMPLETED"
grep -q "with $STUDY_CPUS jobs" "logs/robust-$JOB.log" ||
    die "robust.sbatch did not fly with --jobs $STUDY_CPUS: $(tail -n 3 "logs/robust-$JOB.log")"
say "job $JOB: $(grep -o 'flew [0-9]* flights.*' "logs/robust-$JOB.log")"
tool compare-study "$WORK/local-study" results/robust || die "the study under Slurm differs from the study without Slurm"
phase_end

phase_start "study, job killed and resubmitted"
STUDY_ARGS=(study.toml --seeds 6) # 4 condition points x 11 controllers x 6 seeds = 264 flights
local_study "$WORK/local-study-kill" "${STUDY_ARGS[@]:1}" --jobs 2
TOTAL=$(count "$WORK/local-study-kill/flights" '*.json')
cd "$(submit_dir study-kill)"
JOB=$(submit --cpus-per-task=1 robust.sbatch "${STUDY_ARGS[@]}")
wait_files results/robust/flights '*.json' 20
scancel "$JOB"
wait_gone "$JOB"
expect_states "$JOB" "- CANCELLED"
KEPT=$(count results/robust/flights '*.json')
[ "$KEPT" -lt "$TOTAL" ] || die "the study finished its $TOTAL flights before it was cancelled: nothing was killed"
say "job $JOB cancelled with $KEPT of $TOTAL flights written"
JOB=$(submit --cpus-per-task=1 robust.sbatch "${STUDY_ARGS[@]}")
wait_gone "$JOB"
expect_states "$JOB" "- COMPLETED"
grep -q "flights to fly ($KEPT kept)" "logs/robust-$JOB.log" ||
    die "the resubmitted study did not keep the $KEPT flights: $(grep 'flights to fly' "logs/robust-$JOB.log")"
say "resubmitted as $JOB: $(grep -o '[0-9]* flights to fly.*' "logs/robust-$JOB.log")"
tool compare-study "$WORK/local-study-kill" results/robust ||
    die "the killed and resubmitted study differs from the study without Slurm"
phase_end

cd "$REPO"
stop_cluster
