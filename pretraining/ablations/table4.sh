#!/usr/bin/env bash
# Issue 32, Table 4 (the feedback loop: Types 1, 2 and full) at the CPU scale: every row from
# the same neutral start (stereo alone, never a Lidar loss: lsn/specs/ablation-neutral-stereo.json,
# trained into pretraining/ablations/neutral-stereo/), three seeds a row, one shared recipe
# (lsn/specs/ablation-table4-{full,type1,type2}.json: only feedback.mode differs). Each run is
# resumable: run the script again and every row goes on where it stopped; a finished row
# is skipped. About 2 s a step on 2 CPU cores, 600 steps a row.
#
#   LSN=.venv/bin/lsn pretraining/ablations/table4.sh [--threads 2]
#   START=pretraining/ablations/neutral-supervised/neutral-supervised.safetensors ...  # the other start
set -euo pipefail
LSN=${LSN:-lsn}
here=$(dirname "$0")
start=${START:-"$here/neutral-stereo/neutral-stereo.safetensors"}
if [ ! -f "$start" ]; then
    echo "table4.sh: the neutral start $start is missing: train it first:" >&2
    echo "  $LSN train ablation-neutral-stereo --out $here/neutral-stereo --export $start" >&2
    exit 2
fi
for seed in 0 1 2; do
    for mode in full type1 type2; do
        out="$here/table4/$(basename "$start" .safetensors)/$mode-seed$seed"
        "$LSN" train "ablation-table4-$mode" --out "$out" --init "$start" --seed "$seed" \
            --export "$out/weights.safetensors" --no-progress "$@"
    done
done
