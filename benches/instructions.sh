#!/usr/bin/env bash
# Instructions per world-step of the world step, counted by valgrind (cachegrind, no cache
# simulation): a figure that does not move with the machine's load, for A/B comparisons of
# step changes on noisy machines, where timings of the same build vary by 30% and more.
# Valgrind is not a dependency of the build or the tests; this script needs it installed.
#
# Usage: benches/instructions.sh [binary]
#   binary: a built `step_profile` example (default: builds target/release/examples/step_profile).
#
# Each figure is the difference of two runs (S and 2S ticks), so the batch's setup cancels.
# Two batches: 4,096 worlds (`tamp bench sim`'s, full chunks) and one world (a one-tree
# search's, one live lane of a chunk). The step runs its AVX2 copy under valgrind (which
# reports AVX2 but not AVX-512), the one this project's machines dispatch to.
#
# Caveats: `rep` string instructions count once per iteration (a `memset` of 3 KB counts about
# 3,000), and the count is a proxy for time only where the code is compute-bound, as the step
# is: 1,307 instructions per world-step ran in about 88 ns on a 2.6 GHz AMD EPYC (Zen 5), 229
# cycles at that clock. Confirm a kept change's time with `step_profile`, alternating builds.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! command -v valgrind > /dev/null; then
    echo "valgrind is not installed (Debian: apt-get install valgrind)" >&2
    exit 2
fi
bin=${1:-}
if [ -z "$bin" ]; then
    cargo build --release -q -p tamp-engine --example step_profile
    bin=target/release/examples/step_profile
fi
count() { # steps worlds -> instructions
    valgrind --tool=cachegrind --cache-sim=no --cachegrind-out-file=/dev/null "$bin" "$1" "$2" 2>&1 \
        | awk '/I *refs/ {gsub(",", "", $NF); print $NF}'
}
per_step() { # steps worlds -> instructions per world-step, one decimal
    local a b
    a=$(count "$1" "$2")
    b=$(count $((2 * $1)) "$2")
    awk -v a="$a" -v b="$b" -v n=$(($1 * $2)) 'BEGIN { printf "%.1f", (b - a) / n }'
}
echo "one world: $(per_step 20000 1) instructions per world-step"
echo "step_instructions_per_world_step: $(per_step 40 4096)"
