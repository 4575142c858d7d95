#!/usr/bin/env bash
# Run a sweep as N shards in N background processes on this machine, then merge them: the
# same commands a Slurm or Kubernetes job array runs, one per task.
#
#   experiments/cluster/local-shards.sh EXPERIMENT N OUT_DIR [--set KEY=VALUE ...]
#
# Shard K goes to OUT_DIR/shards/shard-K (its log next to it), the merged run folder to
# OUT_DIR/run. Each shard gets one thread unless EHATUNE_THREADS says otherwise. The ehatune
# binary is $EHATUNE, else `ehatune` on the PATH.
set -euo pipefail
if [ $# -lt 3 ]; then
  echo "usage: $0 EXPERIMENT N OUT_DIR [--set KEY=VALUE ...]" >&2
  exit 2
fi
experiment=$1 n=$2 out=$3
shift 3
ehatune=${EHATUNE:-ehatune}
threads=${EHATUNE_THREADS:-1}
case $n in '' | *[!0-9]* | 0)
  echo "$0: N must be a whole number >= 1, not '$n'" >&2
  exit 2
  ;;
esac
mkdir -p "$out/shards"
pids=()
for ((k = 0; k < n; k++)); do
  "$ehatune" sweep "$experiment" "$@" --shard "$k/$n" --threads "$threads" --quiet \
    --out "$out/shards/shard-$k" >"$out/shards/shard-$k.log" 2>&1 &
  pids+=($!)
done
failed=0
for ((k = 0; k < n; k++)); do
  if ! wait "${pids[$k]}"; then
    echo "$0: shard $k/$n failed (see $out/shards/shard-$k.log); rerun it with: $ehatune sweep --resume $out/shards/shard-$k" >&2
    failed=1
  fi
done
if [ $failed = 1 ]; then
  exit 1
fi
shards=()
for ((k = 0; k < n; k++)); do shards+=("$out/shards/shard-$k"); done
exec "$ehatune" merge "${shards[@]}" --out "$out/run" --quiet
