#!/usr/bin/env bash
# One task of a sharded sweep on a Slurm job array: task K evaluates shard K of N of the
# design into $RESULTS/shards/shard-K. Submit the whole job (array and merge) with
# slurm-submit.sh, or by hand:
#
#   sbatch --array=0-63 --export=ALL,EXPERIMENT=experiments/sweep.toml,RESULTS=results/big \
#       experiments/cluster/slurm-sweep.sbatch
#
# `--shard auto` reads SLURM_ARRAY_TASK_ID, SLURM_ARRAY_TASK_MIN and SLURM_ARRAY_TASK_COUNT,
# so the array's size is the shard count. A task that was pre-empted or timed out resumes
# where it stopped when the array task is requeued (the shard folder holds its rows).
#SBATCH --job-name=ehatune-sweep
#SBATCH --array=0-63
#SBATCH --cpus-per-task=4
#SBATCH --mem-per-cpu=1G
#SBATCH --time=01:00:00
#SBATCH --output=ehatune-sweep-%A_%a.log
#SBATCH --requeue
set -euo pipefail
: "${EXPERIMENT:?set EXPERIMENT to the experiment file}"
: "${RESULTS:?set RESULTS to the folder for the shards and the merged run}"
ehatune=${EHATUNE:-ehatune}
shard="$RESULTS/shards/shard-$SLURM_ARRAY_TASK_ID"
mkdir -p "$RESULTS/shards"
if [ -f "$shard/manifest.json" ]; then
  # a requeued task: continue the shard it started
  exec srun "$ehatune" sweep --resume "$shard" --threads "${SLURM_CPUS_PER_TASK:-1}" --quiet
fi
exec srun "$ehatune" sweep "$EXPERIMENT" --shard auto --threads "${SLURM_CPUS_PER_TASK:-1}" \
  --quiet --out "$shard"
