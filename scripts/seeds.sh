#!/usr/bin/env bash
# The search comparisons of docs/racing.md: tune one experiment (with optional --set overrides)
# on a list of seeds, sign each result off with `ehatune verify` (4096 fresh scenarios of that
# seed, the same for every variant), and print one line per seed and the mean. Run it once per
# variant with the same seeds; compare the verify column seed by seed (the tuning, held-out,
# re-ranking and verify scenarios of a seed are shared by every variant).
#
#   scripts/seeds.sh NAME EXPERIMENT "SEED SEED ..." [--set key=value ...]
#
# Needs target/release/ehatune (or EHATUNE=path). Runs go to ${WORK:-/tmp/ehatune-seeds}/NAME-SEED.
set -euo pipefail
cd "$(dirname "$0")/.."
[ $# -ge 3 ] || { sed -n 2,10p "$0" >&2; exit 2; }
name=$1 exp=$2 seeds=$3
shift 3
bin=${EHATUNE:-target/release/ehatune} w=${WORK:-/tmp/ehatune-seeds}
[ -x "$bin" ] || { echo "$0: no $bin (cargo build --release)" >&2; exit 2; }
mkdir -p "$w"
for seed in $seeds; do
  out=$w/$name-$seed
  rm -rf "$out"
  s=$(date +%s.%N)
  "$bin" tune "$exp" --quiet --out "$out" --set seed="$seed" "$@" >"$out.log" 2>&1 ||
    { echo "$0: tune failed, see $out.log" >&2; exit 1; }
  e=$(date +%s.%N)
  "$bin" verify "$out" --quiet >"$out.verify.log" 2>&1 || true
  python3 - "$out" "$name" "$seed" "$(echo "$e - $s" | bc)" <<'PY'
import json, sys
out, name, seed, wall = sys.argv[1:]
best = json.load(open(out + "/best.json"))
episodes = json.load(open(out + "/manifest.json"))["episodes"]
held_out = best["summary"]["holdout_objective"]
rerank = next((c["rerank_objective"] for c in best.get("rerank", {}).get("candidates", [])
               if c["index"] == best["index"]), float("nan"))
verify = json.load(open(out + "/verify/verify.json"))["monte_carlo"]["objective"]
print(f"{name:20s} seed {seed:>5s} episodes {episodes:7d} held-out {held_out:.4f} "
      f"re-ranking {rerank:.4f} verify {verify:.4f} wall {float(wall):5.1f} s", flush=True)
PY
done | tee "$w/$name.txt"
python3 - "$w/$name.txt" <<'PY'
import sys
rows = [l.split() for l in open(sys.argv[1])]
col = lambda k: [float(r[r.index(k) + 1]) for r in rows]
n = len(rows)
print(f"{rows[0][0]:20s} mean over {n} seeds: episodes {sum(col('episodes')) / n:.0f} "
      f"held-out {sum(col('held-out')) / n:.4f} verify {sum(col('verify')) / n:.4f}")
PY
