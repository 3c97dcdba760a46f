#!/usr/bin/env bash
# Issue 41: the runs of Tables 5, 6 and the plane row, one table after the other, each from
# the supervised neutral start (tables.sh says why). Resumable: run it again (same command)
# and every run goes on from its last.pt; finished runs only re-export their weights.
#
#   cd /work/main && setsid nohup pretraining/ablations/run-issue41.sh \
#       > pretraining/ablations/run-issue41.nohup.log 2>&1 &
#
# setsid makes the script the leader of its own process group (PGID = its PID), so the whole
# tree (this script, tables.sh, xargs, the lsn train runs) pauses and resumes at once:
#
#   kill -STOP -- -PGID     # pause every run (e.g. while timing something)
#   kill -CONT -- -PGID     # resume
#
# (kill -STOP PID on this script alone would pause the script, not the runs doing the work.)
# Each table's output: pretraining/ablations/<table>.nohup.log; each run's:
# pretraining/ablations/<table>/neutral-supervised/<row>-seed<s>.log and its log.jsonl.
# JOBS, THREADS, LSN, START, PYTHON: as tables.sh takes them (defaults 2, 1, .venv/bin/lsn).
set -uo pipefail
cd "$(dirname "$0")/../.."
export JOBS=${JOBS:-2} THREADS=${THREADS:-1} LSN=${LSN:-.venv/bin/lsn}
failed=()
# Seed 0 of every table first (each table then has a row set to judge), then seed 1; the
# tables of a phase run at once (three single-thread runs on the two cores: the plane table
# has one row, so it goes beside Table 6's two).
run() {  # run TABLE SEEDS [ROWS]: tables.sh for those seeds (and rows, comma-separated; all
         # when none), its output appended to TABLE.nohup.log
    echo "run-issue41.sh: $1 seeds $2${3:+ rows $3} from $(date -u +%FT%TZ)"
    if SEEDS=$2 ROWS=${3//,/ } pretraining/ablations/tables.sh "$1" \
        >> "pretraining/ablations/$1.nohup.log" 2>&1
    then
        echo "run-issue41.sh: $1 seeds $2 done $(date -u +%FT%TZ)"
    else
        echo "run-issue41.sh: $1 seeds $2 failed, see pretraining/ablations/$1.nohup.log"
        return 1
    fi
}
# The last phase: a third seed of Table 5's pair whose paired interval straddled 1 over seeds
# 0 and 1 (L_w+L_s+L_l+L_p against L_w+L_s+L_l: 1.04x [1.00, 1.09], issue 41).
for phase in "table5:0" "table6:0 plane:0" "table5:1" "table6:1 plane:1" \
        "table5:2:all,warping-smoothness-lidar"; do
    pids=()
    for job in $phase; do
        IFS=: read -r table seeds rows <<< "$job"
        run "$table" "$seeds" "$rows" & pids+=($!)
    done
    for i in "${!pids[@]}"; do
        wait "${pids[$i]}" || failed+=("$(echo $phase | cut -d' ' -f$((i + 1)))")
    done
done
[ ${#failed[@]} -eq 0 ] || { echo "run-issue41.sh: failed: ${failed[*]}"; exit 1; }
echo "run-issue41.sh: all done"
