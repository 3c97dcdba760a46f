#!/usr/bin/env bash
# Issue 32: the runs of an ablation table at the CPU scale, one shared recipe a table (the
# shipped run specs lsn/specs/ablation-<table>-<row>.json: only the ablated factor differs),
# every row from one start, several seeds. Each run is resumable: run the script again and
# every row goes on where it stopped; a finished row only re-exports its weights.
#
#   JOBS=2 LSN=.venv/bin/lsn pretraining/ablations/tables.sh TABLE
#
# TABLE        rows                                       seeds  start
# table4       full type1 type2 (feedback.mode)           0 1 2  neutral-supervised (below)
# table5       all lidar warping-smoothness               0 1    neutral-supervised
#              warping-smoothness-lidar (the loss terms)
# table6       no-fusion early (fusion; "late" is          0 1    neutral-supervised, fitted
#              table5's all)                                     to each row (below)
# plane        hard (soft is table5's all)                0 1    neutral-supervised
#
# The start of Tables 5, 6 and the plane row (issue 41): Table 4's supervised neutral start
# (neutral-supervised/neutral-supervised.safetensors: stereo learned from the synthetic
# ground truth, never a Lidar input or loss), not the initialisation. Judged on the 31 tune
# scenes (64-line Lidar, 0.5x, the network alone, bad-3), the first design's runs from the
# initialisation (table5/init, stopped at 600 / 650 of 1,500 steps) scored all 0.229
# [0.170, 0.296] and lidar 0.201 [0.144, 0.262] (initialisation 0.925, neutral-supervised
# 0.458), but all of it from the Lidar: on KITTI 0.13 / 0.11, on the Middlebury and ETH3D
# scenes 0.51 / 0.46 (neutral-supervised 0.49), and with no Lidar input 0.930 / 0.913, the
# initialisation's 0.919 (neutral-supervised 0.483): they had learned no stereo matching, so
# a loss table from there says nothing about the losses (pretraining/ablations/NOTES-issue41.md).
# START=init: from the initialisation (table5/init holds those first runs; their data mix
# had the Middlebury pairs, which the recipe no longer has: a resumed one mixes both).
#
# Table 6's rows have other architectures than the start (no Lidar branch; early fusion),
# which lsn train --init does not load (it is strict), so each gets the start fitted to it
# (fit_start.py: lsn.ablation.start_weights, what fits copied, a new input channel zero),
# written once as <runs>/start-<row>.safetensors; the other tables load the start as it is.
#
# Runs go to pretraining/ablations/<TABLE>/<start>/<row>-seed<s>/ (<start>: the start's
# name, or "init"), each with last.pt, log.jsonl, run.json and weights.safetensors, and the
# command's output beside it (<row>-seed<s>.log). START overrides the start (a safetensors
# file, or init). JOBS rows run at once, each on THREADS torch threads (default 2 x 1: on
# the 2 cores that trained 1.6x the steps a second of one row on 2 threads, 0.98 against
# 0.62). PYTHON (for fit_start.py): default the python beside $LSN, else python3. SEEDS
# overrides the table's seeds (e.g. SEEDS=0: one seed of every table first), ROWS its rows
# (e.g. ROWS="all warping-smoothness-lidar" SEEDS=2: a third seed of one pair alone).
set -euo pipefail
LSN=${LSN:-lsn}
JOBS=${JOBS:-2}
THREADS=${THREADS:-1}
here=$(dirname "$0")
table=${1:?usage: tables.sh table4|table5|table6|plane}
shift
fit=
case "$table" in
    table4) rows="full type1 type2"; seeds="0 1 2"
            start=${START:-"$here/neutral-supervised/neutral-supervised.safetensors"} ;;
    table5) rows="all lidar warping-smoothness warping-smoothness-lidar"; seeds="0 1"
            start=${START:-"$here/neutral-supervised/neutral-supervised.safetensors"} ;;
    table6) rows="no-fusion early"; seeds="0 1"; fit=1
            start=${START:-"$here/neutral-supervised/neutral-supervised.safetensors"} ;;
    plane) rows="hard"; seeds="0 1"
           start=${START:-"$here/neutral-supervised/neutral-supervised.safetensors"} ;;
    *) echo "tables.sh: TABLE: expected table4, table5, table6 or plane, got $table" >&2
       exit 2 ;;
esac
if [ -n "${ROWS:-}" ]; then
    for row in $ROWS; do
        case " $rows " in *" $row "*) ;; *)
            echo "tables.sh: ROWS: expected some of \"$rows\" for $table, got $row" >&2
            exit 2 ;;
        esac
    done
    rows=$ROWS
fi
[ "$start" = init ] && start=
if [ -n "$start" ] && [ ! -f "$start" ]; then
    echo "tables.sh: the start $start is missing; Table 4's is trained by:" >&2
    echo "  $LSN train ablation-neutral-supervised --out $here/neutral-supervised" \
         "--export $here/neutral-supervised/neutral-supervised.safetensors" >&2
    exit 2
fi
runs="$here/$table/$( [ -n "$start" ] && basename "$start" .safetensors || echo init)"
mkdir -p "$runs"
if [ -n "$fit" ] && [ -n "$start" ]; then  # Table 6: the start fitted to each row, once
    python=${PYTHON:-$(dirname "$(command -v "$LSN")")/python}
    [ -x "$python" ] || python=python3
    for row in $rows; do
        [ -f "$runs/start-$row.safetensors" ] || "$python" "$here/fit_start.py" "$start" \
            "ablation-$table-$row" "$runs/start-$row.safetensors"
    done
fi
export LSN start runs THREADS table fit
seeds=${SEEDS:-$seeds}
for seed in $seeds; do
    for row in $rows; do
        echo "$row $seed"
    done
done | xargs -P "$JOBS" -L 1 bash -c '
    out="$runs/$0-seed$1"
    init=(); [ -n "$start" ] && init=(--init "$start")
    [ -n "$start" ] && [ -n "$fit" ] && init=(--init "$runs/start-$0.safetensors")
    "$LSN" train "ablation-$table-$0" --out "$out" "${init[@]}" --seed "$1" \
        --export "$out/weights.safetensors" --no-progress --threads "$THREADS" \
        > "$out.log" 2>&1 && echo "tables.sh: $table $0 seed $1 done" || {
        echo "tables.sh: $table $0 seed $1 failed, see $out.log" >&2; exit 255; }'
