#!/usr/bin/env bash
# Train a run spec in stages of EVERY steps up to TOTAL, keeping the weights at each stage's
# end as OUT/step-N.safetensors (for the learning curve). Resumable: rerun the same command
# and it goes on from OUT/last.pt; the stages the run is already past are skipped (their
# weights are what was kept then, if anything: lsn train --export at a step below the run's
# would export its last checkpoint instead).
#   pretraining/staged.sh SPEC OUT INIT EVERY TOTAL [lsn train options...]
set -euo pipefail
spec=$1 out=$2 init=$3 every=$4 total=$5
shift 5
lsn=${LSN:-lsn}
python=${PYTHON:-python}
run_step() {  # the step of OUT/last.pt, 0 without one
    [ -f "$out/last.pt" ] || { echo 0; return; }
    "$python" -c "import sys, torch; print(torch.load(sys.argv[1], map_location='cpu', \
weights_only=False)['step'])" "$out/last.pt"
}
start=()
[ -f "$out/last.pt" ] || start=(--init "$init")
for ((step = every; step <= total; step += every)); do
    [ "$(run_step)" -lt "$step" ] || continue
    "$lsn" train "$spec" --out "$out" --steps "$step" --no-progress "${start[@]}" "$@"
    start=()
    "$lsn" train "$spec" --out "$out" --steps "$step" --no-progress \
        --export "$out/step-$step.safetensors" "$@" > /dev/null
done
