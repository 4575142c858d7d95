#!/usr/bin/env bash
# The merge step of a sharded sweep: joins $RESULTS/shards/shard-* into $RESULTS/run (then
# its firmware export and report). slurm-submit.sh submits it with
# --dependency=afterok:<array job>, so it starts when every shard has finished.
#SBATCH --job-name=ehatune-merge
#SBATCH --cpus-per-task=4
#SBATCH --mem=4G
#SBATCH --time=00:30:00
#SBATCH --output=ehatune-merge-%j.log
set -euo pipefail
: "${RESULTS:?set RESULTS to the folder of the shards}"
ehatune=${EHATUNE:-ehatune}
exec srun "$ehatune" merge "$RESULTS"/shards/shard-* --out "$RESULTS/run" \
  --threads "${SLURM_CPUS_PER_TASK:-1}" --quiet
