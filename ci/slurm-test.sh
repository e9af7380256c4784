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
trap cleanup EXIT
trap 'exit 130' INT TERM

[ "$(id -u)" -eq 0 ] || die "run as root (slurmd runs jobs as their user, and packages may need installing)"
[ -f "$DOC" ] || die "$DOC not found"

# ---------------------------------------------------------------------------------------------
# 1. Packages: Slurm's controller, node daemon and client, munge (its authentication), python3
#    (for the comparisons). Debian 12: slurm-wlm 22.05, munge 0.5.15.
# ---------------------------------------------------------------------------------------------
phase_start "install (apt)"
PKGS=(munge slurmctld slurmd slurm-client)
command -v python3 >/dev/null || PKGS+=(python3)
MISSING=()
for p in "${PKGS[@]}"; do
    dpkg-query -W -f='${db:Status-Status}' "$p" 2>/dev/null | grep -qx installed || MISSING+=("$p")
done
if [ ${#MISSING[@]} -gt 0 ]; then
    say "installing ${MISSING[*]}"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -q >/dev/null || die "apt-get update failed"
    # No recommends: they pull in documentation, mail and MPI packages the test does not need. In a
    # container without systemd, the packages' own services are not started (policy-rc.d); on a
    # machine with systemd they may start, which does not disturb this test (its own ports, socket).
    apt-get install -y -q --no-install-recommends "${MISSING[@]}" >/dev/null ||
        die "apt-get install ${MISSING[*]} failed"
else
    say "already installed: ${PKGS[*]}"
fi
for c in munged mungekey munge unmunge slurmctld slurmd sbatch squeue sinfo scontrol scancel python3; do
    command -v "$c" >/dev/null || die "$c not found after the install"
done
say "$(slurmctld -V), $(munged -V 2>&1 | awk '{ print $1 }')"
phase_end

# ---------------------------------------------------------------------------------------------
# 2. Build, and copy the binaries so that builds by others during the test change nothing.
# ---------------------------------------------------------------------------------------------
phase_start "build (cargo)"
WORK=$(mktemp -d /tmp/quadpinn-slurm.XXXXXX)
chmod 755 "$WORK" # munged wants every directory above its socket searchable by all
mkdir -p "$WORK/bin" "$WORK/log"
# The binaries of `cargo test --workspace --release` (target/release/{xtask,quadpinn}, built for the
# integration tests): after ci/test's tests nothing is left to build.
(cd "$REPO" && cargo test --workspace --release --locked --no-run) || die "cargo build failed"
TARGET=${CARGO_TARGET_DIR:-$REPO/target}
cp "$TARGET/release/xtask" "$TARGET/release/quadpinn" "$WORK/bin/"
say "binaries copied to $WORK/bin"
phase_end

# ---------------------------------------------------------------------------------------------
# 3. The cluster: munged with its own key and socket, slurmctld and slurmd in the foreground
#    (-D) in the background, every file under $WORK. SLURM_CONF points the clients (and the jobs,
#    which inherit the environment) at this cluster.
# ---------------------------------------------------------------------------------------------
phase_start "cluster start"
# Not a job of another cluster (the SLURM_TEST_* settings were read above).
for v in $(compgen -v SLURM_ || true); do unset "$v"; done
for p in "$PORT" $((PORT + 1)); do
    if (: <"/dev/tcp/127.0.0.1/$p") 2>/dev/null; then
        die "port $p is in use (another slurmctld/slurmd?): set SLURM_TEST_PORT"
    fi
done
mkdir -p "$WORK/munge" "$WORK/state" "$WORK/spool" "$WORK/run"
chmod 755 "$WORK/munge"
SOCKET=$WORK/munge/munge.socket.2
mungekey --create --keyfile="$WORK/munge/munge.key" # 0600, owned by root, who runs munged
munged --foreground --key-file="$WORK/munge/munge.key" --socket="$SOCKET" \
    --pid-file="$WORK/run/munged.pid" --seed-file="$WORK/munge/munged.seed" \
    >"$WORK/log/munged.log" 2>&1 &
MUNGED_PID=$!
for i in $(seq 50); do
    munge -n -S "$SOCKET" 2>/dev/null | unmunge -S "$SOCKET" >/dev/null 2>&1 && break
    kill -0 "$MUNGED_PID" 2>/dev/null || die "munged exited: $(tail -n 5 "$WORK/log/munged.log")"
    [ "$i" -eq 50 ] && die "munged does not answer on $SOCKET"
    sleep 0.1
done
say "munged (pid $MUNGED_PID) answers on $SOCKET"

CPUS=$(nproc)
MEM_MB=$(awk '/^MemTotal:/ { print int($2 / 1024 * 0.9) }' /proc/meminfo) # slurmd drains a node that has less than configured
export SLURM_CONF=$WORK/slurm.conf
cat >"$SLURM_CONF" <<EOF
# A one-node cluster for ci/slurm-test.sh (generated).
ClusterName=quadpinn-ci
SlurmctldHost=localhost
SlurmctldPort=$PORT
SlurmdPort=$((PORT + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$SOCKET
StateSaveLocation=$WORK/state
SlurmdSpoolDir=$WORK/spool
SlurmctldPidFile=$WORK/run/slurmctld.pid
SlurmdPidFile=$WORK/run/slurmd.pid
SlurmctldLogFile=$WORK/log/slurmctld.log
SlurmdLogFile=$WORK/log/slurmd.log
# No cgroups (none in a container): processes tracked through /proc, no task binding.
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
MailProg=/bin/true
SchedulerType=sched/backfill
# Start a job as soon as resources free up (the default delays batch jobs by up to 3 s).
SchedulerParameters=batch_sched_delay=0
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
# Finished jobs stay known to scontrol for 10 minutes (their exit state is checked there).
MinJobAge=600
KillWait=5
NodeName=localhost NodeAddr=127.0.0.1 CPUs=$CPUS RealMemory=$MEM_MB State=UNKNOWN
PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP
EOF
slurmctld -D -i -f "$SLURM_CONF" >"$WORK/log/slurmctld.out" 2>&1 &
SLURMCTLD_PID=$!
slurmd -D -N localhost -f "$SLURM_CONF" >"$WORK/log/slurmd.out" 2>&1 &
SLURMD_PID=$!
for i in $(seq 300); do
    state=$(sinfo -h -n localhost -o %T 2>/dev/null || true)
    [ "$state" = idle ] && break
    kill -0 "$SLURMCTLD_PID" 2>/dev/null || die "slurmctld exited: $(tail -n 5 "$WORK/log/slurmctld.out")"
    kill -0 "$SLURMD_PID" 2>/dev/null || die "slurmd exited: $(tail -n 5 "$WORK/log/slurmd.out")"
    [ "$i" -eq 300 ] && die "the node is not idle after 60 s (state '$state'): $(scontrol show node localhost 2>&1 | grep -i reason)"
    sleep 0.2
done
say "slurmctld (pid $SLURMCTLD_PID) and slurmd (pid $SLURMD_PID) up: node localhost idle, $CPUS CPUs, $MEM_MB MB"
phase_end

# ---------------------------------------------------------------------------------------------
# 4. The scripts from docs/cluster.md, and helpers for the phases below: a python3 tool (the
#    extraction from the docs, the tiny configs, the comparisons), a submit directory, waiting for
#    jobs and checking how they ended.
# ---------------------------------------------------------------------------------------------
phase_start "scripts from docs/cluster.md"
TOOL=$WORK/tool.py
cat >"$TOOL" <<'PY'
"""Helpers of ci/slurm-test.sh: python3 tool.py COMMAND ARGS (exit 1 with a message on failure)."""
import json, os, sys

def fail(msg):
    print(f"[slurm-test] {msg}", file=sys.stderr)
    sys.exit(1)

def blocks(doc):
    """The ```bash blocks of a markdown file, as text."""
    out, cur = [], None
    for line in open(doc, encoding="utf-8").read().splitlines(keepends=True):
        if cur is None and line.rstrip("\n") == "```bash":
            cur = []
        elif cur is not None and line.rstrip("\n") == "```":
            out.append("".join(cur))
            cur = None
        elif cur is not None:
            cur.append(line)
    return out

def script(doc, name):
    """The bash block whose second line is `# NAME: ...`."""
    hits = [b for b in blocks(doc) if len(b.splitlines()) > 1 and b.splitlines()[1].startswith(f"# {name}: ")]
    if len(hits) != 1:
        fail(f"{doc}: {len(hits)} ```bash blocks whose second line is '# {name}: ...' (want 1)")
    return hits[0]

def block(doc, needle):
    """The one bash block that contains NEEDLE."""
    hits = [b for b in blocks(doc) if needle in b]
    if len(hits) != 1:
        fail(f"{doc}: {len(hits)} ```bash blocks contain {needle!r} (want 1)")
    return hits[0]

def derive(src, cut, replacements, tail=""):
    """SRC (up to the line CUT, if given) with every replacement applied once, then TAIL."""
    text = open(src, encoding="utf-8").read()
    if cut:
        if cut not in text:
            fail(f"{src}: {cut!r} not found")
        text = text[: text.index(cut)]
    for a, b in replacements:
        if a not in text:
            fail(f"{src}: {a!r} not found: update ci/slurm-test.sh's tiny config")
        text = text.replace(a, b, 1)
    return text + tail

def tiny_grid(repo):
    # As xtask/tests/cli.rs a_tiny_grid_runs_resumes_and_reports.
    return derive(f"{repo}/configs/ablation.toml", None, [
        ("depths = [6, 5, 4]", "depths = [6]"),
        ("width = 128", "width = 4"),
        ('activations = ["tanh", "sigmoid"]', 'activations = ["tanh"]'),
        ("points = 256", "points = 8"),
        ("sweep_per_decade = 2", "sweep_per_decade = 1"),
        ("sweep_epochs = 200", "sweep_epochs = 2"),
    ])

def tiny_study(repo):
    # As tests/cli.rs tiny_study: a short star, a small PINN, 2 seeds, 2 conditions and a 2-point sweep.
    return derive(f"{repo}/configs/robust.toml", "# The first condition", [
        ("initial_hover_s = 2.0", "initial_hover_s = 0.5"),
        ("leg_s = 3.64", "leg_s = 2.5"),
        ("pause_s = 1.0", "pause_s = 0.2"),
        ("epochs = 10000", "epochs = 20"),
        ("points = 256", "points = 16"),
        ("hidden = [128, 128, 128, 128, 128, 128]", "hidden = [8, 8]"),
        ("seeds = 20", "seeds = 2"),
    ], '''
[[condition]]
name = "ideal"

[[condition]]
name = "indoor-ekf"
estimator = "ekf"

[[sweep]]
name = "mass"
base = "ideal"
parameter = "mass_factor"
values = [0.9, 1.1]
''')

# --- Comparisons. Wall times are the only thing allowed to differ: the `timing` objects of the
# grid's run and sweep records and of the study's PINN records, the `time_s` aggregates of the
# grid report's tables.json and its markdown tables' `time s` column. Everything else must be
# byte-identical; hidden files (temporaries of a killed writer) are counted, not compared.

def files(d):
    """{relative path: path} of the files under d, and the hidden ones (a killed writer's temporaries)."""
    out, hidden = {}, []
    for root, dirs, names in os.walk(d):
        for n in names:
            rel = os.path.relpath(os.path.join(root, n), d)
            if any(part.startswith(".") for part in rel.split(os.sep)):
                hidden.append(os.path.join(root, n))
            else:
                out[rel] = os.path.join(root, n)
    return out, hidden

def hidden_note(hidden):
    if not hidden:
        return "no hidden temporaries"
    return f"{len(hidden)} hidden temporaries left by killed writers (skipped): " + ", ".join(hidden)

def strip(v, keys):
    if isinstance(v, dict):
        return {k: strip(x, keys) for k, x in v.items() if k not in keys}
    if isinstance(v, list):
        return [strip(x, keys) for x in v]
    return v

def md_without_time(text):
    """Blanks the `time s` column of every markdown table that has one."""
    out, col, width = [], None, None
    for line in text.splitlines():
        if line.startswith("|"):
            cells = line.split("|")
            if col is None and " time s " in cells:
                col, width = cells.index(" time s "), len(cells)
            if col is not None and len(cells) == width:
                cells[col] = " - "
            line = "|".join(cells)
        else:
            col = None
        out.append(line)
    return "\n".join(out)

def grid_normalised(path, rel):
    """A grid file as compared: JSON without its wall times, markdown without its time column."""
    data = open(path, "rb").read()
    if rel.endswith(".json"):
        return json.dumps(strip(json.loads(data), {"timing", "time_s"}), sort_keys=True)
    if rel.endswith(".md"):
        return md_without_time(data.decode())
    return data

def study_normalised(path, rel):
    """A study file as compared: the PINN records without their `timing`, everything else as bytes."""
    data = open(path, "rb").read()
    if rel.startswith("pinns" + os.sep) and rel.endswith(".json"):
        return json.dumps(strip(json.loads(data), {"timing"}), sort_keys=True)
    return data

def compare(what, want_dir, got, normalised, skip=()):
    """got: {rel: path} (a union of directories). Every file of want_dir must be in got, equal."""
    want, _ = files(want_dir)
    want = {r: p for r, p in want.items() if not any(r.startswith(s) for s in skip)}
    got = {r: p for r, p in got.items() if not any(r.startswith(s) for s in skip)}
    bad = []
    for r in sorted(set(want) | set(got)):
        if r not in got:
            bad.append(f"missing under Slurm: {r}")
        elif r not in want:
            bad.append(f"only under Slurm: {r}")
        elif normalised(want[r], r) != normalised(got[r], r):
            bad.append(f"differs: {r} ({want[r]} vs {got[r]})")
    if bad:
        fail(f"{what}: {len(bad)} of {len(want)} files differ from the run without Slurm:\n  " + "\n  ".join(bad[:20]))
    return len(want)

def compare_grid(local, report_local, shards, report_slurm):
    """A local grid directory against the union of the shard directories (each run in one shard,
    a sweep possibly in several: every copy is compared), and the two reports."""
    union, hidden = {}, []
    want, _ = files(local)
    for s in shards:
        got, h = files(s)
        hidden += h
        for r, p in got.items():
            if r in ("shards", "report") or r.startswith("report" + os.sep):
                continue
            if r in union and r.startswith("runs" + os.sep):
                fail(f"{r} is in two shards: {union[r]} and {p}")
            if r in union and r in want:  # grid.toml, sweeps, ...: every copy must match
                if grid_normalised(p, r) != grid_normalised(want[r], r):
                    fail(f"grid: differs: {r} ({want[r]} vs {p})")
            union[r] = p
    n = compare("grid results", local, union, grid_normalised, skip=("report",))
    m = compare("grid report", report_local, files(report_slurm)[0], grid_normalised)
    print(f"{n} result files and {m} report files equal (timing aside); {hidden_note(hidden)}")

def compare_study(local, slurm):
    # invocation-*.json: the provenance of each invocation (wall time, jobs), outside the records.
    got, hidden = files(slurm)
    n = compare("study", local, got, study_normalised, skip=("invocation-",))
    print(f"{n} files equal (the PINN records' timing aside); {hidden_note(hidden)}")

cmd, args = sys.argv[1], sys.argv[2:]
if cmd == "script":
    sys.stdout.write(script(*args))
elif cmd == "block":
    sys.stdout.write(block(*args))
elif cmd == "tiny-grid":
    sys.stdout.write(tiny_grid(*args))
elif cmd == "tiny-study":
    sys.stdout.write(tiny_study(*args))
elif cmd == "compare-grid":
    compare_grid(args[0], args[1], args[2:-1], args[-1])
elif cmd == "compare-study":
    compare_study(*args)
else:
    fail(f"unknown command {cmd}")
PY
PYTHON=$(python3 -c 'import sys; print(sys.executable)') # the interpreter itself, not a (slow) pyenv shim
tool() { "$PYTHON" "$TOOL" "$@"; }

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

# ---------------------------------------------------------------------------------------------
# 8. Shutdown: slurmctld and slurmd through scontrol, then munged; the trap does the same (and
#    removes the scratch directory) whenever the script stops.
# ---------------------------------------------------------------------------------------------
cd "$REPO"
phase_start "shutdown"
scontrol shutdown >/dev/null
for pid in $SLURMD_PID $SLURMCTLD_PID; do
    for _ in $(seq 100); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
done
kill "$MUNGED_PID" 2>/dev/null || true
for pid in $SLURMD_PID $SLURMCTLD_PID $MUNGED_PID; do
    for _ in $(seq 100); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    kill -0 "$pid" 2>/dev/null && die "daemon pid $pid did not stop"
    wait "$pid" 2>/dev/null || true
done
SLURMD_PID="" SLURMCTLD_PID="" MUNGED_PID=""
say "slurmctld, slurmd and munged stopped"
phase_end
