#!/usr/bin/env bash
# Issue 32, Table 4 (the feedback loop: Types 1, 2 and full) at the CPU scale: every row from
# the same neutral start (never a Lidar loss nor a Lidar input), three seeds a row, one
# shared recipe (lsn/specs/ablation-table4-{full,type1,type2}.json: only feedback.mode
# differs, 400 steps). Each run is resumable: run the script again and every row goes on
# where it stopped; a finished row only re-exports its weights.
#
#   START=pretraining/ablations/neutral-supervised/neutral-supervised.safetensors \
#   JOBS=2 LSN=.venv/bin/lsn pretraining/ablations/table4.sh
#
# START: the neutral start (default: the supervised-synthetic one, which learned stereo;
# the self-supervised neutral-stereo one did not, see pretraining/README.md). JOBS rows run
# at once, each on THREADS torch threads (default 2 rows x 1 thread: on the 2 cores that
# trained 1.6x the steps a second of one row on 2 threads, 0.98 against 0.62). A row takes
# ~1.8 s a step (Type 1) to ~2.4 s (a Verify pass too) with two rows running.
set -euo pipefail
LSN=${LSN:-lsn}
JOBS=${JOBS:-2}
THREADS=${THREADS:-1}
here=$(dirname "$0")
start=${START:-"$here/neutral-supervised/neutral-supervised.safetensors"}
if [ ! -f "$start" ]; then
    echo "table4.sh: the neutral start $start is missing: train it first:" >&2
    echo "  $LSN train ablation-neutral-supervised --out $here/neutral-supervised" \
         "--export $start" >&2
    exit 2
fi
runs="$here/table4/$(basename "$start" .safetensors)"
export LSN start runs THREADS
for seed in 0 1 2; do
    for mode in full type1 type2; do
        echo "$mode $seed"
    done
done | xargs -P "$JOBS" -L 1 bash -c '
    out="$runs/$0-seed$1"
    "$LSN" train "ablation-table4-$0" --out "$out" --init "$start" --seed "$1" \
        --export "$out/weights.safetensors" --no-progress --threads "$THREADS" \
        > "$out.log" 2>&1 && echo "table4.sh: $0 seed $1 done" || {
        echo "table4.sh: $0 seed $1 failed, see $out.log" >&2; exit 255; }'
