#!/usr/bin/env bash
# The paper's whole simulation section (noise, compression, exploration, residual; 50 trials per cell) with both
# arms, VIEW as published and viewil (residual-viewil is viewil's residual study), timed per study, into one results
# database, then one report of the studies with its "Paper claims" table.
#   bash benchmarks/paper_section.sh [OUT_DIR] [WORKERS]
# Prints "study seconds" per study and the total. Re-running resumes (finished trials are skipped), so only a run
# into a fresh OUT_DIR is a measurement.
set -euo pipefail
out=${1:-runs/paper}
workers=${2:-2}
viewil=${VIEWIL:-.venv/bin/viewil}
mkdir -p "$out"
t0=$(date +%s)
for study in noise compression exploration residual residual-viewil; do
    start=$(date +%s)
    "$viewil" campaign run "campaigns/$study.toml" --db "$out/results.db" --workers "$workers" --no-progress \
        > "$out/$study.log" 2>&1
    echo "$study $(( $(date +%s) - start )) s"
done
echo "total $(( $(date +%s) - t0 )) s"
"$viewil" report --db "$out/results.db" --out "$out/report" > "$out/report.log" 2>&1
echo "report: $out/report"
