#!/bin/bash
# A roboloop sweep as a SLURM job array: 8 shards of one batch, each on its own node,
# then one merge. Submit with:   sbatch docs/slurm_sweep.sbatch
# and, when every task is done:  roboloop merge results/shard-* --out results/all
#SBATCH --job-name=roboloop-sweep
#SBATCH --array=0-7
#SBATCH --cpus-per-task=8
#SBATCH --time=02:00:00
#SBATCH --output=results/slurm-%A_%a.log
set -euo pipefail
# The sweep; tests/slurm/run.sh submits a small one through the ROBOLOOP_* variables.
SHARDS="${ROBOLOOP_SHARDS:-8}"
SCENE="${ROBOLOOP_SCENE:-scenes/mr_scenario2.ron}"
SEEDS="${ROBOLOOP_SEEDS:-0..400}"
SET="${ROBOLOOP_SET:-robots[0].sensors.camera.tilt_down_deg=20,30,40}"
mkdir -p results
# Every task sees the same plan (scenarios x --set grid x seeds) and runs the runs whose
# canonical index is SLURM_ARRAY_TASK_ID modulo SHARDS. A task that is preempted and
# requeued resumes from its own runs.jsonl.
roboloop batch "$SCENE" \
    --seeds "$SEEDS" \
    --set "$SET" \
    --jobs "${SLURM_CPUS_PER_TASK}" \
    --shard "${SLURM_ARRAY_TASK_ID}/${SHARDS}" \
    --out "results/shard-${SLURM_ARRAY_TASK_ID}"
