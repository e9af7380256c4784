# ci/slurm/cluster.sh: the one-node Slurm cluster of ci/slurm-test.sh, sourced by it: the packages,
# the binaries, the daemons started and stopped. Each phase is a function; ci/slurm/lib.sh's
# helpers and the settings of ci/slurm-test.sh (REPO, PORT, WORK, ...) are used.

# ---------------------------------------------------------------------------------------------
# 1. Packages: Slurm's controller, node daemon and client, munge (its authentication), python3
#    (for the comparisons). Debian 12: slurm-wlm 22.05, munge 0.5.15.
# ---------------------------------------------------------------------------------------------
install_packages() {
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
}

# ---------------------------------------------------------------------------------------------
# 2. Build, and copy the binaries so that builds by others during the test change nothing.
# ---------------------------------------------------------------------------------------------
build_binaries() {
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
}

# ---------------------------------------------------------------------------------------------
# 3. The cluster: munged with its own key and socket, slurmctld and slurmd in the foreground
#    (-D) in the background, every file under $WORK. SLURM_CONF points the clients (and the jobs,
#    which inherit the environment) at this cluster.
# ---------------------------------------------------------------------------------------------
start_cluster() {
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
}

# ---------------------------------------------------------------------------------------------
# 8. Shutdown: slurmctld and slurmd through scontrol, then munged; the trap does the same (and
#    removes the scratch directory) whenever the script stops.
# ---------------------------------------------------------------------------------------------
stop_cluster() {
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
}
