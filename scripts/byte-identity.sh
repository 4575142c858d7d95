#!/usr/bin/env bash
# Compares the outputs of two ehatune builds byte for byte: a refactoring must not change a
# number. Usage:
#   scripts/byte-identity.sh BASE_REV            # builds BASE_REV in a git worktree, then HEAD's working tree
#   OLD_BIN=/path/ehatune NEW_BIN=/path/ehatune scripts/byte-identity.sh
# It runs tune (default.toml), sweep (sweep.toml), paper, export (c, fixed point, json, toml),
# simulate --json, simulate --scenarios --json and analyze --json with both binaries and
# compares evaluations.csv, history.csv, best.json, export_check.json, the firmware files,
# report.md and every JSON printed. Exit 0 when all are identical, 1 with the differing files.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
work="$(mktemp -d)"
trap 'rm -rf "$work"; [ -n "${tree:-}" ] && git -C "$root" worktree remove --force "$tree" >/dev/null 2>&1 || true' EXIT

if [ -z "${OLD_BIN:-}" ]; then
  base="${1:?usage: scripts/byte-identity.sh BASE_REV (or set OLD_BIN and NEW_BIN)}"
  tree="$work/base-tree"
  git worktree add --detach "$tree" "$base" >/dev/null
  (cd "$tree" && CARGO_TARGET_DIR="$root/target/byte-identity-base" cargo build --release --quiet --bin ehatune)
  OLD_BIN="$root/target/byte-identity-base/release/ehatune"
fi
if [ -z "${NEW_BIN:-}" ]; then
  cargo build --release --quiet --bin ehatune
  NEW_BIN="$root/target/release/ehatune"
fi

outputs() { # BIN DIR
  local bin="$1" d="$2"
  mkdir -p "$d"
  "$bin" tune experiments/default.toml --quiet --threads 2 --out "$d/tune" >"$d/tune.stdout"
  "$bin" sweep experiments/sweep.toml --quiet --threads 2 --out "$d/sweep" >"$d/sweep.stdout"
  "$bin" export "$d/tune" --format c --fixed-point --out "$d/export-c" >"$d/export-c.stdout"
  "$bin" export "$d/tune" --format json --out "$d/export.json" >/dev/null
  "$bin" export "$d/tune" --format toml --candidate 5 --force --out "$d/export.toml" >/dev/null
  "$bin" paper --out "$d/paper" --json >"$d/paper.json"
  for f in p585 nl-i nl-p hammer flow-disturbance micro-step whatif-rail; do
    "$bin" simulate "experiments/paper/$f.toml" --json >"$d/simulate-$f.json"
    "$bin" analyze "experiments/paper/$f.toml" --json >"$d/analyze-$f.json"
  done
  "$bin" analyze experiments/default.toml --json >"$d/analyze-default.json"
  "$bin" simulate experiments/default.toml --scenarios 16 --threads 2 --json >"$d/scenarios-default.json"
}

echo "base: $OLD_BIN"; outputs "$OLD_BIN" "$work/old"
echo "new:  $NEW_BIN"; outputs "$NEW_BIN" "$work/new"

# Text that legitimately differs between two runs: the run folder's path (old/ vs new/; verify.json
# names its run), wall times and the commit. Everything else must match byte for byte.
normalise() { sed -E -e "s#$work/(old|new)#RUN#g" -e 's/in [0-9]+\.[0-9]+ ?s/in T s/g' \
  -e 's/[0-9.]+ candidates\/s/N candidates\/s/g' -e 's/commit [0-9a-f]{7,40}(-dirty)?/commit C/g' "$1"; }
# The two intended output changes of the seams release, undone on both sides before a second
# comparison: evaluations.csv gained `scenarios_met` (which scenarios a row met; its chained
# `row_checksum` changes with it) and the percentile columns are named `_percentile`, not
# `_p90` (best.json's summaries likewise). A file equal after this is listed, not failed.
intended() { python3 - "$1" <<'PY'
import csv, json, sys
p = sys.argv[1]
if p.endswith("evaluations.csv"):
    rows = list(csv.reader(open(p)))
    keep = [i for i, h in enumerate(rows[0]) if h not in ("scenarios_met", "row_checksum")]
    w = csv.writer(sys.stdout, lineterminator="\n")
    for r in rows:
        w.writerow([r[i].replace("_percentile", "_p90") if r is rows[0] else r[i] for i in keep])
else:
    sys.stdout.write(open(p).read().replace('"settling_time_s_percentile"', '"settling_time_s_p90"'))
PY
}
status=0 n=0 as_intended=""
while IFS= read -r f; do
  rel="${f#"$work/old/"}"
  case "$rel" in
    */manifest.json) continue ;; # timings, thread count, start time by design
    */.lock) continue ;; # the pid of the run that held the folder
  esac
  n=$((n + 1))
  if [ ! -f "$work/new/$rel" ]; then
    echo "MISSING in new: $rel"; status=1
  elif ! cmp -s "$f" "$work/new/$rel"; then
    case "$rel" in
      *.md|*.html|*.stdout|*/verify/verify.json)
        if ! diff -q <(normalise "$f") <(normalise "$work/new/$rel") >/dev/null; then
          echo "DIFFERS: $rel"; diff <(normalise "$f") <(normalise "$work/new/$rel") | head -5; status=1
        fi ;;
      */evaluations.csv|*/best.json)
        if cmp -s <(intended "$f") <(intended "$work/new/$rel"); then
          as_intended="$as_intended $rel"
        else
          echo "DIFFERS: $rel"; status=1
        fi ;;
      *) echo "DIFFERS: $rel"; status=1 ;;
    esac
  fi
done < <(find "$work/old" -type f | sort)
[ -n "$as_intended" ] && echo "differ only by the intended changes (scenarios_met, _p90 → _percentile):$as_intended"
[ "$status" = 0 ] && echo "byte-identical: $n files (report text after normalising paths, wall times and the commit; the files above after undoing the intended changes)"
exit "$status"
