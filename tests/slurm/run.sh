#!/usr/bin/env bash
# A sweep on a real SLURM scheduler: starts a one-node cluster on this machine from
# Debian's packages (munge, slurmctld, slurmd; installed with apt-get when missing),
# submits docs/slurm_sweep.sbatch as a job array over a small sweep, merges the shards
# with `roboloop merge`, and compares the merged summary.json with the unsharded
# batch's, field by field (tests/slurm/compare.py). Stops every daemon it started.
#
#   tests/slurm/run.sh [ROBOLOOP_BINARY]        (default: target/debug/roboloop)
#
# Run by `ROBOLOOP_SLURM_TEST=1 cargo test --test slurm_sweep` and by .ci/run. Needs root
# (the daemons, apt-get). Everything it writes is under target/slurm-test/.
set -euo pipefail
cd "$(dirname "$0")/../.."
root="$(pwd)"
bin="$(realpath "${1:-target/debug/roboloop}")"
work="$root/target/slurm-test"
shards=2
seeds="0..4"
sets='robots[0].sensors.camera.tilt_down_deg=20,30'
scene="scenes/mr_go_to_goal.ron"

if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
    echo "== installing slurm and munge (Debian packages)"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq slurmctld slurmd slurm-client munge >/dev/null
fi

rm -rf "$work"
mkdir -p "$work"/{spool,state,log,munge,bin}
host="$(hostname -s)"
cpus="$(nproc)"
mem_mb=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 / 2 ))

# munge: a key and a socket of our own, so nothing else on the machine is touched.
dd if=/dev/urandom bs=1 count=1024 of="$work/munge/munge.key" status=none
chmod 400 "$work/munge/munge.key"
sock="$work/munge/munge.socket"
munged --key-file="$work/munge/munge.key" --socket="$sock" \
    --pid-file="$work/munge/munged.pid" --log-file="$work/log/munged.log" \
    --seed-file="$work/munge/munge.seed" --force

conf="$work/slurm.conf"
cat > "$conf" <<EOF
ClusterName=roboloop-test
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$sock
CredType=cred/munge
MpiDefault=none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
SlurmctldPort=26817
SlurmdPort=26818
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/log/slurmctld.log
SlurmdLogFile=$work/log/slurmd.log
NodeName=$host CPUs=$cpus RealMemory=$mem_mb State=UNKNOWN
PartitionName=test Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
export SLURM_CONF="$conf"

cleanup() {
    for pidfile in "$work/slurmd.pid" "$work/slurmctld.pid" "$work/munge/munged.pid"; do
        if [ -f "$pidfile" ]; then
            kill "$(cat "$pidfile")" 2>/dev/null || true
        fi
    done
}
trap cleanup EXIT

slurmctld -f "$conf"
slurmd -f "$conf"
for _ in $(seq 1 60); do
    if sinfo -h -o '%T' 2>/dev/null | grep -qE '^(idle|mixed|allocated)'; then
        break
    fi
    sleep 1
done
sinfo

# The job file runs `roboloop` from PATH, in the folder it was submitted from.
ln -sf "$bin" "$work/bin/roboloop"
cp "$scene" "$work/"
cd "$work"
mkdir -p results
# The sweep goes to the job through the environment (--export=ALL): sbatch's own
# --export=NAME=VALUE list splits at commas, which the --set grid has.
job=$(PATH="$work/bin:$PATH" ROBOLOOP_SHARDS=$shards ROBOLOOP_SCENE="$(basename "$scene")" \
    ROBOLOOP_SEEDS="$seeds" ROBOLOOP_SET="$sets" \
    sbatch --parsable --wait --export=ALL \
    --array="0-$((shards - 1))" --cpus-per-task=1 \
    "$root/docs/slurm_sweep.sbatch") || {
    echo "the job array failed; its logs:" >&2
    cat results/slurm-*.log >&2 || true
    exit 1
}
echo "job array $job done"
sacct -j "$job" 2>/dev/null || squeue || true
cat results/slurm-*.log

"$bin" merge results/shard-* --out results/merged
"$bin" batch "$(basename "$scene")" --seeds "$seeds" --set "$sets" --jobs "$cpus" --out results/whole
python3 "$root/tests/slurm/compare.py" results/merged/summary.json results/whole/summary.json
