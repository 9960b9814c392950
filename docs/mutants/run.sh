#!/bin/sh
# One shard of the mutation run of docs/verification.md#mutation-testing,
# in two passes, with its record written to docs/mutants/.
#
#   sh docs/mutants/run.sh K [N]        # shard K of N (default 8), round-robin
#
# Run from the repository's root, on a clean tree (the record names the
# commit). Pass 1 runs the unit tests alone (`--lib`, a 30 s minimum
# timeout): about 6 s a mutant instead of 20-30 s. Pass 2 runs the misses
# of pass 1 again with the repository's configuration (`--lib --test
# proofs`). A mutant caught by the unit tests is caught by the full command,
# which runs them too, so the outcome of a mutant is that of pass 2 where it
# ran, else that of pass 1.
#
# The record, docs/mutants/COMMIT-shard-K.tsv, has one line per mutant of the
# shard, tab-separated: outcome (caught, missed, unviable, timeout; notrun
# if the run stopped before it), the pass that decided it (1, 2; 0 if not
# run) and the mutant's name as `cargo mutants --list` prints it.
# docs/mutants/summarize.sh counts the records per file or per folder.
#
# Environment: SET=NAME FILES="GLOB..." runs only the files of those globs
# (in place of the configuration's examine_globs; its exclusions kept),
# sharded as the whole, into the record docs/mutants/COMMIT-NAME-shard-K.tsv
# (a run of newly examined files, or a confirmation of some old ones);
# IN_PLACE=1 mutates the working tree itself (faster: no copy
# and no cold build per pass; cargo-mutants restores each file, but do not
# edit the tree meanwhile); OUT=DIR keeps cargo-mutants' output folders
# there (default: a folder under ${TMPDIR:-/tmp}); RECORDS=DIR writes the
# record there instead of docs/mutants/ (to run this script, from a newer
# checkout, on a worktree of an older commit: the record is named by the
# commit of the tree it runs in); RESUME=1 takes pass 1's outcomes from the
# shard's record, if there is one, instead of running pass 1 again (to finish
# a shard whose pass 2 was cut off: the record is written when pass 1 ends,
# and pass 2 runs again whole).
set -eu
K=${1:?usage: sh docs/mutants/run.sh K [N]}
N=${2:-8}
[ -f .cargo/mutants.toml ] || { echo "run.sh: run it from the repository's root" >&2; exit 2; }
if [ -n "$(git status --porcelain --untracked-files=no)" ]; then
    echo "run.sh: the tree has uncommitted changes; the record would not be of a commit" >&2
    exit 2
fi
C=$(git rev-parse --short=7 HEAD)
HERE=$(cd "$(dirname "$0")" && pwd)
OUT=${OUT:-$(mktemp -d "${TMPDIR:-/tmp}/ccmpc-mutants-XXXXXX")}
RECORDS=${RECORDS:-docs/mutants}
mkdir -p "$OUT" "$RECORDS"
if [ -n "${FILES:-}" ]; then
    [ -n "${SET:-}" ] || { echo "run.sh: FILES needs SET, the record's name" >&2; exit 2; }
    REC=$RECORDS/$C-$SET-shard-$K.tsv
else
    REC=$RECORDS/$C-shard-$K.tsv
fi
PLACE=""
if [ "${IN_PLACE:-0}" = 1 ]; then
    PLACE="--in-place"
    # A mutant that fails a property test makes proptest write its case to a
    # regression file of the tree; put those back at the end.
    git ls-files --others --exclude-standard > "$OUT/untracked-before.txt"
    restore() {
        git ls-files -z -- '*proptest-regressions*' | xargs -0 -r git checkout -q --
        git ls-files --others --exclude-standard -- '*proptest-regressions*' |
            grep -vxF -f "$OUT/untracked-before.txt" | while IFS= read -r f; do rm -f -- "$f"; done
    }
    trap restore EXIT
fi

# Pass 1's configuration: the repository's, with the unit tests alone.
LIB="$OUT/lib.toml"
awk '/^additional_cargo_test_args = / { print "additional_cargo_test_args = []"; print "additional_cargo_args = [\"--lib\"]"; next }
     /^minimum_test_timeout = / { print "minimum_test_timeout = 30"; next }
     { print }' .cargo/mutants.toml > "$LIB"
grep -q '^additional_cargo_args = \["--lib"\]' "$LIB" || { echo "run.sh: could not derive pass 1's configuration" >&2; exit 2; }
# Both passes' configurations with FILES in place of examine_globs.
only() {
    awk -v files="$FILES" '
        /^examine_globs = \[/ { skip = 1; n = split(files, f, " "); printf "examine_globs = ["
            for (i = 1; i <= n; i++) printf "%s\"%s\"", (i > 1 ? ", " : ""), f[i]; print "]"; next }
        skip && /^\]/ { skip = 0; next }
        !skip { print }' "$1" > "$2"
    grep -q '^examine_globs = \["' "$2" || { echo "run.sh: could not derive the configuration of FILES" >&2; exit 2; }
}
FULL=.cargo/mutants.toml
if [ -n "${FILES:-}" ]; then
    only "$LIB" "$OUT/lib-files.toml" && LIB="$OUT/lib-files.toml"
    only .cargo/mutants.toml "$OUT/full-files.toml" && FULL="$OUT/full-files.toml"
fi

cargo mutants --config "$LIB" --list --shard "$K/$N" --sharding round-robin > "$OUT/list.txt"

# The outcome of each mutant of the list from one or two output folders.
record() {
    awk -F '\t' -v list="$OUT/list.txt" -v pass2="$OUT/pass2/" '
        FILENAME == list { order[++n] = $0; next }
        {
            f = FILENAME; sub(/.*\//, "", f); sub(/\.txt$/, "", f)
            pass = (index(FILENAME, pass2) == 1) ? 2 : 1
            if (pass == 1 || got[$0] == "missed") { got[$0] = f; by[$0] = pass }
        }
        END { for (i = 1; i <= n; i++) {
                  m = order[i]
                  if (m in got) printf "%s\t%d\t%s\n", got[m], by[m], m
                  else printf "notrun\t0\t%s\n", m } }
    ' "$OUT/list.txt" "$@"
}
# The outcomes that cargo-mutants writes a list of, one file each.
OUTCOMES="caught missed unviable timeout"
outcomes() { for o in $OUTCOMES; do
    [ -f "$1/mutants.out/$o.txt" ] && printf '%s\n' "$1/mutants.out/$o.txt"; done; }

if [ "${RESUME:-0}" = 1 ] && [ -f "$REC" ]; then
    # Pass 1's outcome lists from the record: a mutant that pass 2 decided
    # was a miss of pass 1. The record must be of this very list, and whole.
    cut -f 3 "$REC" | cmp -s - "$OUT/list.txt" ||
        { echo "run.sh: $REC does not list the mutants of shard $K/$N of this tree" >&2; exit 2; }
    if cut -f 1 "$REC" | grep -qx notrun; then
        echo "run.sh: $REC has mutants that pass 1 did not run; run the shard without RESUME" >&2
        exit 2
    fi
    mkdir -p "$OUT/pass1/mutants.out"
    for o in $OUTCOMES; do
        awk -F '\t' -v o="$o" '($2 == 2 ? "missed" : $1) == o { print $3 }' "$REC" \
            > "$OUT/pass1/mutants.out/$o.txt"
    done
    echo "run.sh: pass 1's outcomes from $REC"
else
    if [ "${RESUME:-0}" = 1 ]; then
        echo "run.sh: RESUME=1 but no record $REC yet; running pass 1" >&2
    fi
    status=0
    cargo mutants --config "$LIB" $PLACE --shard "$K/$N" --sharding round-robin \
        -o "$OUT/pass1" || status=$?
    # cargo-mutants exits 2 when a mutant is missed and 3 on a timeout; anything
    # else but 0 means the run itself failed (the baseline, a usage error).
    case $status in 0|2|3) ;; *) echo "run.sh: pass 1 failed ($status); see $OUT/pass1" >&2; exit 1 ;; esac
fi
# shellcheck disable=SC2046
record $(outcomes "$OUT/pass1") > "$REC"

MISSED="$OUT/pass1/mutants.out/missed.txt"
if [ -s "$MISSED" ]; then
    # One regex that names each miss exactly.
    RE="^($(sed -e 's/[][\\.+*?(){}|^$]/\\&/g' "$MISSED" | paste -sd '|' -))\$"
    status=0
    cargo mutants --config "$FULL" $PLACE -F "$RE" -o "$OUT/pass2" || status=$?
    case $status in 0|2|3) ;; *) echo "run.sh: pass 2 failed ($status); see $OUT/pass2" >&2; exit 1 ;; esac
    # shellcheck disable=SC2046
    record $(outcomes "$OUT/pass1") $(outcomes "$OUT/pass2") > "$REC"
fi
echo "run.sh: $REC"
sh "$HERE/summarize.sh" "$REC"
