#!/usr/bin/env bash
# Regenerates the example traces in data/ from truth.toml (the hidden values):
#   bash experiments/fit/make-data.sh
# Each is a closed-loop `ehatune simulate --trace` of the rig with encoder noise.
set -euo pipefail
cd "$(dirname "$0")/../.."
# a rig records what its controller sees (time, target, encoder reading, motor voltage) and
# its pressure transducers' difference; not the true position or the friction force
keep() { cut -d, -f1,2,4,6,7 "$1" > "$1.tmp" && mv "$1.tmp" "$1"; }
run() { cargo run --release --quiet -- simulate experiments/fit/truth.toml "$@" >/dev/null; keep "${@: -1}"; }
d=experiments/fit/data
run --set duration_s=2.0 --set 'reference.steps=[{ time_s = 0.1, size = 0.01 }]' --set seed=1 --trace $d/step-10mm.csv
run --set duration_s=1.5 --set 'reference.steps=[{ time_s = 0.1, size = 2e-5 }]' --set seed=2 \
    --set controller.kind=nl-p --set controller.switched_gain=2500 --set controller.switch_threshold=5e-6 --trace $d/step-20um.csv
run --set duration_s=2.0 --set 'reference.ramps=[{ start_s = 0.1, end_s = 1.1, rate = 0.005 }]' --set seed=4 --trace $d/ramp-5mm-s.csv
run --set duration_s=2.0 --set 'reference.steps=[{ time_s = 0.1, size = 0.005 }]' --set seed=3 --trace $d/hold-5mm.csv
