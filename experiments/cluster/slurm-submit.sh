#!/usr/bin/env bash
# Submit a sharded sweep to Slurm: an array of N shard tasks, then the merge, which waits for
# all of them (afterok).
#
#   experiments/cluster/slurm-submit.sh EXPERIMENT N RESULTS
#
# e.g. `experiments/cluster/slurm-submit.sh experiments/sweep.toml 64 results/sweep-64`.
# Extra sbatch options (a partition, an account) go in SBATCH_PARTITION, SBATCH_ACCOUNT, ...
# as sbatch reads them from the environment.
set -euo pipefail
if [ $# -ne 3 ]; then
  echo "usage: $0 EXPERIMENT N RESULTS" >&2
  exit 2
fi
experiment=$1 n=$2 results=$3
here=$(cd "$(dirname "$0")" && pwd)
case $n in '' | *[!0-9]* | 0)
  echo "$0: N must be a whole number >= 1, not '$n'" >&2
  exit 2
  ;;
esac
export EXPERIMENT=$experiment RESULTS=$results
array=$(sbatch --parsable --array="0-$((n - 1))" --export=ALL "$here/slurm-sweep.sbatch")
array=${array%%;*}
merge=$(sbatch --parsable --dependency="afterok:$array" --export=ALL "$here/slurm-merge.sbatch")
echo "submitted: shards job $array (array 0-$((n - 1))), merge job ${merge%%;*} after it"
echo "the merged run will be $results/run"
