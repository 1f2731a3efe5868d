#!/usr/bin/env bash
# Fuzz every target for SECONDS each (default 600), one after another, each in one libFuzzer
# process on one core, and print executions and crashes per target.
#
#   scripts/fuzz.sh [SECONDS]            all targets
#   TARGETS="cdr model" scripts/fuzz.sh 60
#
# Needs the nightly toolchain and cargo-fuzz (`cargo install cargo-fuzz`). New corpus entries go
# to fuzz/corpus/TARGET (not committed); the committed seeds are fuzz/seeds/TARGET. A crash
# leaves its input in fuzz/artifacts/TARGET/ and stops that target's run; the script goes on
# with the next target and exits 1 at the end.
set -euo pipefail
cd "$(dirname "$0")/../fuzz"
secs=${1:-600}
targets=${TARGETS:-"mcap_read cdr cdr_schema sqlite protobuf model frame_spec"}

nice cargo +nightly fuzz build -O

crashed=0
printf '%-12s %8s %14s %8s  %s\n' target seconds executions crashes artifact
for t in $targets; do
    mkdir -p "corpus/$t" "artifacts/$t"
    log="artifacts/$t/last-run.log"
    before=$(find "artifacts/$t" -name 'crash-*' -o -name 'oom-*' -o -name 'timeout-*' -o -name 'leak-*' | wc -l)
    start=$(date +%s)
    status=0
    # One process, no -jobs/-fork: one core. Limits make runaway memory or time a finding.
    nice cargo +nightly fuzz run -O "$t" "corpus/$t" "seeds/$t" -- \
        -max_total_time="$secs" -print_final_stats=1 -rss_limit_mb=2048 -timeout=10 \
        -artifact_prefix="artifacts/$t/" >"$log" 2>&1 || status=$?
    took=$(( $(date +%s) - start ))
    runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
    after=$(find "artifacts/$t" -name 'crash-*' -o -name 'oom-*' -o -name 'timeout-*' -o -name 'leak-*' | wc -l)
    found=$((after - before))
    artifact=$(sed -n 's/.*Test unit written to \(.*\)$/\1/p' "$log" | tail -1)
    printf '%-12s %8s %14s %8s  %s\n' "$t" "$took" "${runs:-?}" "$found" "${artifact:--}"
    if [ "$found" -gt 0 ] || [ "$status" -ne 0 ]; then
        crashed=1
        grep -m 5 -E 'panicked|ERROR|SUMMARY' "$log" | sed 's/^/    /' || true
    fi
done
exit "$crashed"
