#!/usr/bin/env bash
# Builds the libFuzzer harnesses of tests/fuzz/ with clang (AddressSanitizer and
# UndefinedBehaviorSanitizer on the whole project) and runs each for FUZZ_SECONDS (default
# 600) on its corpus in tests/fuzz/corpus/<name>/, which grows with what the run finds.
# Crashes, leaks and timeouts land in out/fuzz/<name>/ (libFuzzer's artifact prefix).
#   scripts/fuzz.sh [NAME...]      (default: every harness; FUZZ_SECONDS, FUZZ_BUILD override)
# Prints, per harness, the executions, the coverage libFuzzer reached and the findings.
set -euo pipefail
cd "$(dirname "$0")/.."
SECONDS_EACH=${FUZZ_SECONDS:-600}
BUILD=${FUZZ_BUILD:-build-fuzz}
NAMES=("$@")
[ ${#NAMES[@]} -gt 0 ] || NAMES=(request scene safetensors tokenizer history)
command -v clang++ > /dev/null || { echo "fuzz: clang++ is missing (apt-get install clang)" >&2; exit 2; }
scripts/setup.sh

CC=clang CXX=clang++ cmake -S . -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DVLMHRL_NATIVE=ON -DVLMHRL_FUZZ=ON \
  -DCMAKE_CXX_FLAGS="-fsanitize=address,undefined -fno-sanitize-recover=undefined -fsanitize=fuzzer-no-link" \
  -DCMAKE_C_FLAGS="-fsanitize=address,undefined" > /dev/null
targets=()
for n in "${NAMES[@]}"; do targets+=("vlmhrl-fuzz-$n" "fuzz_replay_$n"); done
cmake --build "$BUILD" -j "${JOBS:-2}" --target "${targets[@]}"

status=0
for n in "${NAMES[@]}"; do
  corpus=tests/fuzz/corpus/$n
  artifacts=out/fuzz/$n
  mkdir -p "$corpus" "$artifacts"
  # The seeds start an empty corpus.
  [ -n "$(ls -A "$corpus")" ] || "$BUILD/tests/fuzz/fuzz_replay_$n" --write-seeds "$corpus" > /dev/null
  log=$artifacts/run.log
  echo "fuzz: $n for $SECONDS_EACH s (corpus $corpus)"
  set +e
  "$BUILD/tests/fuzz/vlmhrl-fuzz-$n" -max_total_time="$SECONDS_EACH" -timeout=10 \
    -rss_limit_mb=4096 -max_len=65536 -artifact_prefix="$artifacts/" -print_final_stats=1 \
    "$corpus" > "$log" 2>&1
  rc=$?
  set -e
  # Keep the corpus minimal: only the inputs that add coverage are committed.
  mkdir -p "$corpus.min"
  "$BUILD/tests/fuzz/vlmhrl-fuzz-$n" -merge=1 "$corpus.min" "$corpus" > "$artifacts/merge.log" 2>&1 &&
    rm -rf "$corpus" && mv "$corpus.min" "$corpus"
  cov=$(grep -o 'cov: [0-9]*' "$log" | tail -1)
  ft=$(grep -o 'ft: [0-9]*' "$log" | tail -1)
  execs=$(grep -o 'stat::number_of_executed_units: [0-9]*' "$log" | grep -o '[0-9]*$')
  findings=$(ls "$artifacts" | grep -E '^(crash|leak|timeout|oom)-' || true)
  echo "fuzz: $n: ${execs:-?} executions, ${cov:-cov: ?}, ${ft:-ft: ?}, corpus $(ls "$corpus" | wc -l) files, exit $rc"
  if [ -n "$findings" ] || [ "$rc" -ne 0 ]; then
    echo "fuzz: $n FOUND: ${findings:-see $log}"
    status=1
  fi
done
exit $status
