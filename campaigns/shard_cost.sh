#!/bin/sh
# What sharding costs (docs/campaigns.md#shards-a-campaign-on-many-machines):
# in alternated pairs, the single run of a campaign and its N shards one
# after another, each on one core, and the ratio of their wall times.
#
#   sh campaigns/shard_cost.sh BINARY [PAIRS [N]]     # default 9 pairs, 4 shards
#
# BINARY is a built `campaign` example. The campaign is `paper_seeds` at 8
# trials per cell and 6 s per trial (40 trials). Every run is pinned to
# core 1 (taskset) with RAYON_NUM_THREADS=1. Needs taskset, awk and date
# with %N.
set -eu
B=${1:?usage: sh campaigns/shard_cost.sh BINARY [PAIRS [N]]}
PAIRS=${2:-9}
N=${3:-4}
ROOT=$(cd "$(dirname "$0")/.." && pwd)
W=$(mktemp -d "${TMPDIR:-/tmp}/ccmpc-shard-cost-XXXXXX")
trap 'rm -rf "$W"' EXIT
sed -e 's/^trials = 1000$/trials = 8\nduration = 6.0/' \
    -e "s|\"../scenarios/paper.toml\"|\"$ROOT/scenarios/paper.toml\"|" \
    "$ROOT/campaigns/paper_seeds.toml" > "$W/c.toml"
grep -q '^duration = 6.0$' "$W/c.toml" || { echo "shard_cost.sh: could not derive the campaign" >&2; exit 2; }
export RAYON_NUM_THREADS=1
now() { date +%s.%N; }
for p in $(seq 1 "$PAIRS"); do
    rm -rf "$W/single" "$W"/shard-*
    t0=$(now)
    taskset -c 1 "$B" "$W/c.toml" --out "$W/single" --quiet > /dev/null
    t1=$(now)
    for k in $(seq 0 $((N - 1))); do
        taskset -c 1 "$B" "$W/c.toml" --out "$W/shard-$k" --shard "$k/$N" --quiet > /dev/null
    done
    t2=$(now)
    awk -v p="$p" -v a="$t0" -v b="$t1" -v c="$t2" -v n="$N" \
        'BEGIN { printf "pair %d: single %.2f s, %d shards %.2f s, ratio %.3f\n", p, b - a, n, c - b, (c - b) / (b - a) }'
done
