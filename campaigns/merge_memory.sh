#!/bin/sh
# The merge's time and peak memory against the number of trials
# (docs/campaigns.md#shards-a-campaign-on-many-machines).
#
#   sh campaigns/merge_memory.sh BINARY [ROWS...]     # default ROWS: 10000 100000
#
# BINARY is a built `campaign` example (e.g. target/debug/examples/campaign
# after `cargo build --example campaign`). For each ROWS, four shards of a
# one-cell campaign of the §4.4 scenario are made from one real row (the
# shard run of one trial, its `trial` column then set to every trial of
# its shard, its manifest's trials per cell set to ROWS), merged with
# GNU time's `%e` and `%M`, and the merged summary's cell checked to hold
# ROWS trials. Needs GNU time (/usr/bin/time) and awk.
set -eu
B=${1:?usage: sh campaigns/merge_memory.sh BINARY [ROWS...]}
shift
[ $# -gt 0 ] || set -- 10000 100000
ROOT=$(cd "$(dirname "$0")/.." && pwd)
W=$(mktemp -d "${TMPDIR:-/tmp}/ccmpc-merge-memory-XXXXXX")
trap 'rm -rf "$W"' EXIT
cat > "$W/c.toml" <<EOF
name = "merge_memory"
seed = 1
trials = 4
duration = 0.2
qp_backend = "active_set"

[[fleets]]
scenario = "$ROOT/scenarios/paper.toml"

[grid]
tightening = ["paper"]
EOF
"$B" "$W/c.toml" --out "$W/one" --shard 0/4 --quiet > /dev/null
ROW=$(sed -n 2p "$W/one/trials.csv")
for R in "$@"; do
    D="$W/r$R"
    for k in 0 1 2 3; do
        mkdir -p "$D/shard-$k"
        sed -e "s/\"index\": 0/\"index\": $k/" -e "s/\"trials\": 4/\"trials\": $R/" \
            "$W/one/shard.json" > "$D/shard-$k/shard.json"
        head -n 1 "$W/one/trials.csv" > "$D/shard-$k/trials.csv"
        printf '%s\n' "$ROW" | awk -F, -v OFS=, -v k="$k" -v r="$R" \
            '{ for (i = k; i < r; i += 4) { $7 = i; print } }' >> "$D/shard-$k/trials.csv"
    done
    /usr/bin/time -f "$R rows: %e s, peak resident memory %M KB" \
        "$B" merge --out "$D/merged" "$D/shard-0" "$D/shard-1" "$D/shard-2" "$D/shard-3" > /dev/null
    grep -q "\"trials\": $R," "$D/merged/summary.json" ||
        { echo "merge_memory.sh: the merged summary does not hold $R trials" >&2; exit 1; }
done
