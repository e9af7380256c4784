# ci/slurm/lib.sh: the helpers of ci/slurm-test.sh, sourced by it: messages, phase timing and
# failure; the clean-up trap; submitting jobs, waiting for them and checking how they ended.

# ---------------------------------------------------------------------------------------------
# Helpers: messages, phase timing, failure.
# ---------------------------------------------------------------------------------------------
now() { date +%s.%N; }
elapsed() { awk -v a="$1" -v b="$(now)" 'BEGIN { printf "%.1f", b - a }'; }
say() { printf '[slurm-test %6ss] %s\n' "$(elapsed "$T0")" "$*"; }
die() {
    printf '\n[slurm-test] FAILED: %s\n' "$*" >&2
    exit 1
}
PHASES=()
phase_start() {
    PHASE=$1
    PHASE_T=$(now)
    say "== $PHASE"
}
phase_end() {
    local d
    d=$(elapsed "$PHASE_T")
    PHASES+=("$(printf '%-34s %7s s' "$PHASE" "$d")")
    say "== $PHASE: done in $d s"
}

# ---------------------------------------------------------------------------------------------
# Clean-up: stop what this script started (the cluster's jobs, then its daemons, by their pids),
# remove the scratch directory unless asked to keep it or something failed.
# ---------------------------------------------------------------------------------------------
WORK=""
MUNGED_PID="" SLURMCTLD_PID="" SLURMD_PID=""
cleanup() {
    local rc=$?
    set +e
    trap - EXIT INT TERM
    if [ -n "$SLURMCTLD_PID" ] && kill -0 "$SLURMCTLD_PID" 2>/dev/null; then
        scancel --quiet --full --user=root 2>/dev/null # jobs of this private cluster only
        scontrol shutdown >/dev/null 2>&1              # stops slurmctld and slurmd
    fi
    for pid in $SLURMD_PID $SLURMCTLD_PID $MUNGED_PID; do
        for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.2; done
        kill -0 "$pid" 2>/dev/null && kill "$pid" 2>/dev/null
    done
    for pid in $SLURMD_PID $SLURMCTLD_PID $MUNGED_PID; do
        for _ in $(seq 25); do kill -0 "$pid" 2>/dev/null || break; sleep 0.2; done
        kill -0 "$pid" 2>/dev/null && kill -9 "$pid" 2>/dev/null
        wait "$pid" 2>/dev/null
    done
    if [ -n "$WORK" ] && [ -d "$WORK" ]; then
        if [ "$rc" -ne 0 ]; then
            echo "--- last lines of the daemons' and jobs' logs ($WORK kept) ---" >&2
            for f in "$WORK"/log/*.log "$WORK"/*/logs/*.log; do
                [ -f "$f" ] && { echo "--- $f" >&2; tail -n 15 "$f" >&2; }
            done
        elif [ "$KEEP" = 1 ]; then
            say "kept $WORK"
        else
            rm -rf "$WORK"
        fi
    fi
    if [ "$rc" -eq 0 ]; then
        echo
        echo "slurm-test: every Slurm result equals its run without Slurm. Phases:"
        printf '  %s\n' "${PHASES[@]}"
        printf '  %-34s %7s s\n' "total" "$(elapsed "$T0")"
    fi
    exit "$rc"
}

# A submit directory as the docs have it: a "clone" with target/release/{xtask,quadpinn}, the
# scripts, the config, and logs/ (the docs' mkdir -p logs).
submit_dir() {
    local d=$WORK/$1
    mkdir -p "$d/target" "$d/logs"
    ln -s "$WORK/bin" "$d/target/release"
    cp "$WORK"/scripts/*.sbatch "$WORK/tiny.toml" "$WORK/study.toml" "$d/"
    echo "$d"
}

# sbatch --parsable, with sbatch's error on failure.
submit() {
    local id
    id=$(sbatch --parsable "$@" 2>&1) || die "sbatch $* failed: $id"
    echo "${id%%;*}"
}
is_job_id() { [[ $1 =~ ^[0-9]+$ ]] || die "not a job id: '$1' ($2)"; }

# Waits until squeue no longer lists the jobs (comma-separated ids).
wait_gone() {
    local ids=$1 t out
    t=$(now)
    while :; do
        out=$(squeue -h -j "$ids" -o '%i %T %r' 2>/dev/null || true)
        [ -z "$out" ] && break
        if awk -v a="$t" -v b="$(now)" -v m="$TIMEOUT" 'BEGIN { exit !(b - a > m) }'; then
            die "jobs $ids still queued after $TIMEOUT s: $out"
        fi
        sleep 0.2
    done
}

# "TASK STATE EXIT" lines of a job (an array: one per task) while slurmctld still knows it.
job_states() {
    scontrol show job -o "$1" 2>/dev/null | awk '{
        task = "-"; state = "?"; code = "?"
        for (i = 1; i <= NF; i++) {
            if ($i ~ /^ArrayTaskId=/) task = substr($i, 13)
            if ($i ~ /^JobState=/) state = substr($i, 10)
            if ($i ~ /^ExitCode=/) code = substr($i, 10)
        }
        print task, state, code }' | sort -n
}

# expect_states JOB "TASK STATE ..." : every task of JOB ended as listed (COMPLETED with 0:0).
expect_states() {
    local job=$1 want=$2 got
    got=$(job_states "$job" | awk '{ printf "%s%s %s", (NR > 1 ? " " : ""), $1, ($2 == "COMPLETED" && $3 != "0:0" ? "FAILED(" $3 ")" : $2) }')
    [ "$got" = "$want" ] || die "job $job ended as '$got', expected '$want' (logs in $(pwd)/logs)"
}

# Waits until DIR holds at least N files matching GLOB (the first results of a running task).
wait_files() {
    local dir=$1 glob=$2 n=$3 t
    t=$(now)
    while :; do
        [ "$(find "$dir" -maxdepth 1 -name "$glob" 2>/dev/null | wc -l)" -ge "$n" ] && break
        if awk -v a="$t" -v b="$(now)" -v m="$TIMEOUT" 'BEGIN { exit !(b - a > m) }'; then
            die "no $n files $glob in $dir after $TIMEOUT s"
        fi
        sleep 0.02
    done
}
count() { find "$1" -maxdepth 1 -name "$2" | wc -l; }

# The local references: the same grid and study, without Slurm, with another --jobs.
local_grid() { # DIR ARGS...
    local d=$1
    shift
    (cd "$WORK" && bin/xtask ablate --grid tiny.toml "$@" --jobs 2 --out "$d" 2>"$d.log" &&
        bin/xtask report "$d" --out "$d-report" >/dev/null 2>>"$d.log") || die "local grid failed: $(tail -n 5 "$d.log")"
}
local_study() { # DIR ARGS...
    local d=$1
    shift
    (cd "$WORK" && bin/quadpinn robust study.toml "$@" --out "$d" >/dev/null 2>"$d.log") ||
        die "local study failed: $(tail -n 5 "$d.log")"
}

