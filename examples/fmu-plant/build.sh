#!/usr/bin/env bash
# Builds hand_eha.fmu, the hand-written FMU of experiments/fmu/hand-eha.toml: compiles
# hand_eha.c with the system's C compiler ($CC, else cc) and packs it with its
# modelDescription.xml into a ZIP (deflated, as FMI tools write them).
#   bash examples/fmu-plant/build.sh [OUT.fmu]   (default: experiments/fmu/hand_eha.fmu)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
out="${1:-$here/../../experiments/fmu/hand_eha.fmu}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
mkdir -p "$work/binaries/linux64"
"${CC:-cc}" -std=gnu99 -O2 -fPIC -shared -fvisibility=hidden \
  -o "$work/binaries/linux64/hand_eha.so" "$here/hand_eha.c" -lm
cp "$here/modelDescription.xml" "$work/"
python3 - "$work" "$out" <<'PY'
import os, sys, zipfile
work, out = sys.argv[1], os.path.abspath(sys.argv[2])
with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
    for name in ("modelDescription.xml", "binaries/linux64/hand_eha.so"):
        z.write(os.path.join(work, name), name)
print(out)
PY
