#!/bin/sh
# Counts of a mutation run's records, per file (and per folder with -f).
#
#   sh docs/mutants/summarize.sh [-f] docs/mutants/COMMIT-shard-*.tsv
#
# Each record is one line per mutant, tab-separated: the outcome (caught,
# missed, unviable, timeout; notrun if the shard stopped before it), the
# pass that decided it (1: the unit tests alone; 2: a miss of pass 1 run
# again with the repository's configuration; 0: not run), and the mutant's
# name as `cargo mutants --list` prints it. The kill rate is
# caught / (caught + missed); timeouts and unviable mutants do not count.
by=file
if [ "$1" = "-f" ]; then by=folder; shift; fi
awk -F '\t' -v by="$by" '
{
    split($3, a, ":"); key = a[1]
    if (by == "folder") {
        if (key ~ /^src\/(eq|prop)[^\/]*(\.rs|\/)/) key = "src/eq*, src/prop*"
        else { split(key, b, "/"); key = b[1] "/" b[2] "/" }
    }
    n[key, $1]++; keys[key] = 1; tot[$1]++
}
END {
    printf "| %s | caught | missed | unviable | timeout | not run | kill rate |\n|---|---|---|---|---|---|---|\n", by
    m = 0; for (k in keys) list[++m] = k
    for (i = 2; i <= m; i++) { v = list[i]; j = i - 1; while (j > 0 && list[j] > v) { list[j + 1] = list[j]; j-- } list[j + 1] = v }
    for (i = 1; i <= m; i++) {
        k = list[i]; c = n[k, "caught"] + 0; s = n[k, "missed"] + 0
        rate = (c + s > 0) ? sprintf("%.1f %%", 100 * c / (c + s)) : "—"
        printf "| `%s` | %d | %d | %d | %d | %d | %s |\n", k, c, s, n[k, "unviable"], n[k, "timeout"], n[k, "notrun"], rate
    }
    c = tot["caught"] + 0; s = tot["missed"] + 0
    printf "| all | %d | %d | %d | %d | %d | %s |\n", c, s, tot["unviable"], tot["timeout"], tot["notrun"], (c + s > 0) ? sprintf("%.1f %%", 100 * c / (c + s)) : "—"
}' "$@"
