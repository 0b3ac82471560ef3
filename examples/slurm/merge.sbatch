#!/usr/bin/env bash
# Merges a study's N shards into the unsharded command's output (on this job's stdout, the
# file of sbatch --output), after every shard of the array has succeeded:
#
#   sbatch --dependency=afterok:ARRAY_JOB_ID --output=OUTDIR/merged.txt \
#       examples/slurm/merge.sbatch N OUTDIR [MERGE ARGS: --json, --out PICTURE, --table FILE]
#
# The shards' states are listed first on stderr (`pathint merge --status`), which goes to
# pathint-merge-JOBID.log unless sbatch --error says otherwise.
#SBATCH --job-name=pathint-merge
#SBATCH --error=pathint-merge-%j.log
#SBATCH --cpus-per-task=1
set -euo pipefail
if [ $# -lt 2 ]; then
    echo "usage: sbatch --dependency=afterok:JOB $0 N OUTDIR [MERGE ARGS...]" >&2
    exit 2
fi
shards=$1
out=$2
shift 2
files=()
for k in $(seq 0 $((shards - 1))); do
    files+=("$out/shard-$k.jsonl")
done
"${PATHINT:-pathint}" merge --status "${files[@]}" >&2
exec "${PATHINT:-pathint}" --quiet merge "${files[@]}" "$@"
