#!/usr/bin/env bash
# The scaling figures of docs/cluster.md: the default tune and the 4,096-point sweep by rayon
# threads, shard processes and MPI ranks, each variant back to back in a pass (ratios are taken
# within a pass: a shared machine's speed drifts), then a check that every variant wrote the same
# files. Needs the default build (target/release) and the MPI build (target/mpi/release:
# `cargo build --release -p ehatune-cli --features mpi --target-dir target/mpi`) and mpirun.
#
#   scripts/scaling.sh [PASSES] [WORK_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
passes=${1:-2} w=${2:-/tmp/ehatune-scaling}
d=target/release/ehatune m=target/mpi/release/ehatune
for b in $d $m; do [ -x $b ] || { echo "$0: no $b (see the header)" >&2; exit 2; }; done
mpirun=(mpirun --oversubscribe)
[ "$(id -u)" = 0 ] && mpirun+=(--allow-run-as-root)
rm -rf "$w" && mkdir -p "$w"
t() {
  local name=$1 s e
  shift
  s=$(date +%s.%N)
  "$@" >"$w/$name.log" 2>&1
  e=$(date +%s.%N)
  printf "%-22s %8.2f s\n" "$name" "$(echo "$e - $s" | bc)"
}
for ((p = 1; p <= passes; p++)); do
  echo "pass $p"
  t tune-rayon-1thr $d tune experiments/default.toml --threads 1 --quiet --out "$w/tr1-$p"
  t tune-rayon-2thr $d tune experiments/default.toml --threads 2 --quiet --out "$w/tr2-$p"
  t tune-mpi-1rank "${mpirun[@]}" -n 1 $m tune experiments/default.toml --threads 1 --quiet --out "$w/tm1-$p"
  t tune-mpi-2rank "${mpirun[@]}" -n 2 $m tune experiments/default.toml --threads 1 --quiet --out "$w/tm2-$p"
  t sweep-rayon-1thr $d sweep experiments/sweep.toml --threads 1 --quiet --out "$w/sr1-$p"
  t sweep-rayon-2thr $d sweep experiments/sweep.toml --threads 2 --quiet --out "$w/sr2-$p"
  t sweep-shards-1proc env EHATUNE=$d EHATUNE_THREADS=1 bash experiments/cluster/local-shards.sh experiments/sweep.toml 1 "$w/ss1-$p"
  t sweep-shards-2proc env EHATUNE=$d EHATUNE_THREADS=1 bash experiments/cluster/local-shards.sh experiments/sweep.toml 2 "$w/ss2-$p"
  t sweep-mpi-2rank "${mpirun[@]}" -n 2 $m sweep experiments/sweep.toml --threads 1 --quiet --out "$w/sm2-$p"
done
for f in evaluations.csv best.json history.csv; do
  for x in tr2-1 tm1-1 tm2-1; do cmp -s "$w/tr1-1/$f" "$w/$x/$f" || echo "tune $f differs: $x"; done
  for x in sr2-1 ss1-1/run ss2-1/run sm2-1; do cmp -s "$w/sr1-1/$f" "$w/$x/$f" || echo "sweep $f differs: $x"; done
done
echo "files compared: every variant's evaluations.csv, best.json and history.csv checked against one thread's"
grep -h "mpi:" "$w"/*.log || true
