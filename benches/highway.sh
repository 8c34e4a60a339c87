#!/usr/bin/env bash
# tamp's world step per core against highway-env's intersection-v0, side by side in one run
# (issue 21's "40,000x"): ROUNDS alternated rounds, each `tamp bench sim --threads 1` then
# highway-env for SECONDS, both pinned to one core, and the ratio of each round; the last line
# is the median ratio, `tamp_per_highway_env: N`.
#
# Usage: benches/highway.sh [rounds (default 5)] [seconds per highway-env run (default 10)]
#
# highway-env is timed by `tamp.bench.highway_ticks_per_s` (the same loop `python -m
# tamp.bench` prints): it needs the Python package (`pip install ./python`) and highway-env
# (`pip install highway-env`), neither of which the build or the tests need. The machines are
# noisy and both sides move with them, so compare the ratios of one run, not absolute rates.
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=${1:-5}
seconds=${2:-10}
if ! python3 -c "import highway_env, tamp.bench" 2> /dev/null; then
    echo "needs highway-env and the tamp Python package (pip install highway-env ./python)" >&2
    exit 2
fi
cargo build --release -q --bin tamp
pin=(taskset -c 0)
command -v taskset > /dev/null || pin=()
ratios=()
for r in $(seq "$rounds"); do
    tamp=$("${pin[@]}" target/release/tamp bench sim --threads 1 | awk '/^world_steps_per_s:/ {print $2}')
    # Run from outside the checkout, so that `tamp` is the installed package, not ./python.
    hw=$(cd / && "${pin[@]}" python3 -W ignore -c \
        "from tamp.bench import highway_ticks_per_s; print(highway_ticks_per_s($seconds))")
    ratio=$(awk -v a="$tamp" -v b="$hw" 'BEGIN { printf "%.0f", a / b }')
    printf 'round %d: tamp %.3f M world-steps/s, highway-env %.1f ticks/s: %sx\n' \
        "$r" "$(awk -v a="$tamp" 'BEGIN { print a / 1e6 }')" "$hw" "$ratio"
    ratios+=("$ratio")
done
median=$(printf '%s\n' "${ratios[@]}" | sort -n | awk '{ v[NR] = $1 } END {
    if (NR % 2) print v[(NR + 1) / 2]; else printf "%.0f", (v[NR / 2] + v[NR / 2 + 1]) / 2 }')
echo "tamp_per_highway_env: $median"
