#!/usr/bin/env bash
# Fuzzes the scene loader for a bounded time:
#   tools/fuzz_scene.sh [SECONDS (default 300)] [JOBS (default 1)]
# Builds test/fuzz/scene_fuzz with clang, libFuzzer, ASan and UBSan in build-fuzz/ (needs
# `apt-get install clang libclang-rt-14-dev`), then runs it from a corpus of the project's scenes
# and the kept regression inputs, with a dictionary of the scene format's keys. A finding is
# written to build-fuzz/findings/ (crash-*, timeout-*, oom-*); reproduce it with
# build-fuzz/scene_fuzz FILE, fix it, and copy it to test/fuzz/regressions/ (scene_regressions_test).
set -euo pipefail
seconds=${1:-300}
jobs=${2:-1}
cd "$(dirname "$0")/.."
command -v clang++ > /dev/null || { echo "fuzz_scene.sh: clang++ not found (apt-get install clang libclang-rt-14-dev)" >&2; exit 2; }

cmake -S . -B build-fuzz -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ \
      -DTHORGRASP_FUZZ=ON -DTHORGRASP_BUILD_TESTS=OFF > /dev/null
cmake --build build-fuzz --target scene_fuzz -j "$(nproc)"

# Corpus: the scenes, the regressions; the dictionary: every quoted key of the format's docs.
mkdir -p build-fuzz/corpus build-fuzz/findings
cp scenes/*.json build-fuzz/corpus/
find test/fuzz/regressions -type f ! -name '*.md' -exec cp {} build-fuzz/corpus/ \;
grep -oh '`[a-z_][a-z0-9_]*`' docs/scene-format.md | tr -d '`' | sort -u | sed 's/.*/"\\"&\\""/' > build-fuzz/scene.dict
printf '%s\n' '"{"' '"}"' '"["' '"]"' '":"' '","' '"true"' '"false"' '"null"' '"1e308"' '"-0"' '"NaN"' >> build-fuzz/scene.dict

# ASan: leaks are not findings here (a loader that throws keeps nothing); UBSan reports abort.
export ASAN_OPTIONS=detect_leaks=0:abort_on_error=1
export UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1
parallel=()
if [ "$jobs" -gt 1 ]; then parallel=(-fork="$jobs" -ignore_crashes=1 -ignore_timeouts=1 -ignore_ooms=1); fi  # go on, collect all
./build-fuzz/scene_fuzz build-fuzz/corpus -dict=build-fuzz/scene.dict -max_total_time="$seconds" -timeout=10 \
    -rss_limit_mb=4096 -max_len=65536 "${parallel[@]}" -artifact_prefix=build-fuzz/findings/ -print_final_stats=1
