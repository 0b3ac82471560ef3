#!/usr/bin/env bash
# One shard of a pathint study; the job array's index is the shard.
#
#   sbatch --array=0-(N-1) examples/slurm/study.sbatch N OUTDIR COMMAND ARGS...
#
# runs `pathint COMMAND ARGS... --shard K/N --out OUTDIR/shard-K.jsonl` as array task K
# (COMMAND: run, sweep, figure slit or figure symmetry; a figure's --out is this one). N is
# given, not read from the array, so that one failed shard can be run again alone:
# `sbatch --array=K ...` with the same N. Set PATHINT to the binary if `pathint` is not on the jobs' PATH.
#SBATCH --job-name=pathint-shard
#SBATCH --cpus-per-task=1
#SBATCH --output=pathint-shard-%A_%a.log
set -euo pipefail
if [ $# -lt 3 ] || [ -z "${SLURM_ARRAY_TASK_ID:-}" ]; then
    echo "usage: sbatch --array=0-(N-1) $0 N OUTDIR COMMAND ARGS..." >&2
    exit 2
fi
shards=$1
out=$2
shift 2
mkdir -p "$out"
# Results do not depend on the thread count: use what the job was given.
exec "${PATHINT:-pathint}" --quiet "$@" \
    --shard "$SLURM_ARRAY_TASK_ID/$shards" --out "$out/shard-$SLURM_ARRAY_TASK_ID.jsonl" \
    --threads "${SLURM_CPUS_PER_TASK:-1}"
