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
# table5       all lidar warping-smoothness               0 1    the initialisation
#              warping-smoothness-lidar (the loss terms)
# table6       no-fusion early (fusion; "late" is          0 1    the initialisation
#              table5's all)
# plane        hard (soft is table5's all)                0 1    the initialisation
#
# Runs go to pretraining/ablations/<TABLE>/<start>/<row>-seed<s>/ (<start>: the start's
# name, or "init"), each with last.pt, log.jsonl, run.json and weights.safetensors, and the
# command's output beside it (<row>-seed<s>.log). START overrides the start (a safetensors
# file). JOBS rows run at once, each on THREADS torch threads (default 2 x 1: on the 2 cores
# that trained 1.6x the steps a second of one row on 2 threads, 0.98 against 0.62).
set -euo pipefail
LSN=${LSN:-lsn}
JOBS=${JOBS:-2}
THREADS=${THREADS:-1}
here=$(dirname "$0")
table=${1:?usage: tables.sh table4|table5|table6|plane}
shift
case "$table" in
    table4) rows="full type1 type2"; seeds="0 1 2"
            start=${START:-"$here/neutral-supervised/neutral-supervised.safetensors"} ;;
    table5) rows="all lidar warping-smoothness warping-smoothness-lidar"; seeds="0 1"
            start=${START:-} ;;
    table6) rows="no-fusion early"; seeds="0 1"; start=${START:-} ;;
    plane) rows="hard"; seeds="0 1"; start=${START:-} ;;
    *) echo "tables.sh: TABLE: expected table4, table5, table6 or plane, got $table" >&2
       exit 2 ;;
esac
if [ -n "$start" ] && [ ! -f "$start" ]; then
    echo "tables.sh: the start $start is missing; Table 4's is trained by:" >&2
    echo "  $LSN train ablation-neutral-supervised --out $here/neutral-supervised" \
         "--export $here/neutral-supervised/neutral-supervised.safetensors" >&2
    exit 2
fi
runs="$here/$table/$( [ -n "$start" ] && basename "$start" .safetensors || echo init)"
mkdir -p "$runs"
export LSN start runs THREADS table
for seed in $seeds; do
    for row in $rows; do
        echo "$row $seed"
    done
done | xargs -P "$JOBS" -L 1 bash -c '
    out="$runs/$0-seed$1"
    init=(); [ -n "$start" ] && init=(--init "$start")
    "$LSN" train "ablation-$table-$0" --out "$out" "${init[@]}" --seed "$1" \
        --export "$out/weights.safetensors" --no-progress --threads "$THREADS" \
        > "$out.log" 2>&1 && echo "tables.sh: $table $0 seed $1 done" || {
        echo "tables.sh: $table $0 seed $1 failed, see $out.log" >&2; exit 255; }'
