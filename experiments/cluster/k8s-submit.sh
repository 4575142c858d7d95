#!/usr/bin/env bash
# Run k8s-sweep.yaml's Indexed Job, wait until every index has completed, then the merge Job.
#
#   experiments/cluster/k8s-submit.sh [TIMEOUT]      (default 24h)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
timeout=${1:-24h}
kubectl apply -f "$here/k8s-sweep.yaml"
kubectl wait --for=condition=complete --timeout="$timeout" job/ehatune-sweep
kubectl apply -f "$here/k8s-merge.yaml"
kubectl wait --for=condition=complete --timeout="$timeout" job/ehatune-merge
echo "merged: see the run folder in the ehatune-data volume (RESULTS/run)"
