#!/bin/sh
# A campaign as a Slurm job array (docs/campaigns.md#shards): task K of N
# runs shard K/N of the campaign into OUT/shard-K; task 0 also submits the
# merge into OUT/merged, a job that waits for every task of the array to
# succeed.
#
#   cargo build --release --example campaign
#   sbatch --array=0-15 campaigns/slurm.sh campaigns/random_fleets.toml out/random_fleets
#
# The array's size is the number of shards, its indices 0 to N - 1 (the
# default below is 8 shards). A task that is requeued or submitted again
# resumes its shard. The campaign binary is target/release/examples/campaign
# below the folder sbatch was called from, or $CCMPC_CAMPAIGN. Paths may not
# hold a single quote.
#SBATCH --job-name=ccmpc-campaign
#SBATCH --array=0-7
#SBATCH --cpus-per-task=4
#SBATCH --time=12:00:00
#SBATCH --output=ccmpc-%A_%a.out
set -eu
if [ $# -ne 2 ]; then
    echo "usage: sbatch [--array=0-(N-1)] $0 CAMPAIGN.toml OUT" >&2
    exit 2
fi
campaign=$1
out=$2
bin=${CCMPC_CAMPAIGN:-target/release/examples/campaign}
k=${SLURM_ARRAY_TASK_ID:?run this script with sbatch --array=0-(N-1)}
n=${SLURM_ARRAY_TASK_COUNT:?run this script with sbatch --array=0-(N-1)}
if [ "${SLURM_ARRAY_TASK_MIN:-0}" -ne 0 ] || [ "${SLURM_ARRAY_TASK_MAX:-$((n - 1))}" -ne $((n - 1)) ]; then
    echo "error: the array's indices must be 0 to N - 1 (--array=0-$((n - 1)))" >&2
    exit 2
fi
case "$bin$campaign$out" in
*\'*)
    echo "error: a path holds a single quote" >&2
    exit 2
    ;;
esac
# The trials run on the cores Slurm gave the task.
export RAYON_NUM_THREADS="${SLURM_CPUS_PER_TASK:-1}"
if [ "$k" -eq 0 ]; then
    merge="'$bin' merge --out '$out/merged'"
    i=0
    while [ "$i" -lt "$n" ]; do
        merge="$merge '$out/shard-$i'"
        i=$((i + 1))
    done
    sbatch --job-name=ccmpc-merge --dependency="afterok:$SLURM_ARRAY_JOB_ID" \
        --output="ccmpc-%j-merge.out" --wrap="$merge"
fi
exec "$bin" "$campaign" --out "$out/shard-$k" --shard "$k/$n" --resume --quiet
