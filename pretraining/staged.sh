#!/usr/bin/env bash
# Train a run spec in stages of EVERY steps up to TOTAL, keeping the weights of each stage's
# end as OUT/step-N.safetensors (for the learning curve); resumable: rerun the same command
# and it goes on from OUT/last.pt (a stage already done is only exported again).
#   pretraining/staged.sh SPEC OUT INIT EVERY TOTAL [lsn train options...]
set -euo pipefail
spec=$1 out=$2 init=$3 every=$4 total=$5
shift 5
lsn=${LSN:-lsn}
start=()
[ -f "$out/last.pt" ] || start=(--init "$init")
for ((step = every; step <= total; step += every)); do
    "$lsn" train "$spec" --out "$out" --steps "$step" --no-progress "${start[@]}" "$@"
    start=()
    "$lsn" train "$spec" --out "$out" --steps "$step" --no-progress \
        --export "$out/step-$step.safetensors" "$@" > /dev/null
done
