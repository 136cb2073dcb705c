#!/usr/bin/env bash
# Records the load figures of docs/benchmarks.md (about 22 minutes): each
# scenario against a fresh aloftd (load_tests/run.sh), results as JSON under
# tests/bench/results/load_*.json and the plan-mix curve as
# docs/load_plan_mix_sweep.svg. Nothing else should run on the machine.
#   load_tests/record.sh [--skip-soak]
set -euo pipefail
cd "$(dirname "$0")/.."
out=tests/bench/results
run() { load_tests/run.sh "$@"; }
run tiny --out $out/load_tiny.json
run overhead --out $out/load_overhead.json
run plan-mix --sweep --sweep.step_s=20 --out $out/load_plan_mix_sweep.json --svg docs/load_plan_mix_sweep.svg
saturation=$(python3 -c "import json; print(json.load(open('$out/load_plan_mix_sweep.json'))['saturation_ok_rps'])")
rate80=$(python3 -c "print(round(0.8 * $saturation, 1))")
rate150=$(python3 -c "print(round(1.5 * $saturation, 1))")
echo "saturation $saturation/s: 80 % is $rate80/s, 150 % is $rate150/s"
run plan-mix --load.rate_per_s="$rate80" --load.duration_s=30 --out $out/load_plan_mix_80.json
run plan-mix --load.rate_per_s="$rate150" --load.duration_s=30 --out $out/load_plan_mix_overload.json
run navigate --load.duration_s=30 --out $out/load_navigate.json
[ "${1:-}" = "--skip-soak" ] || run session-churn --load.warmup_s=30 --load.duration_s=600 \
  --out $out/load_session_churn_soak.json
