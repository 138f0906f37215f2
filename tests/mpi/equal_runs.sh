#!/usr/bin/env bash
# A training command on two MPI processes against the same command on one process: the same
# episodes and evaluations (eval.csv columns equal) and the same updates up to the order of the
# gradient additions (the loss columns 5-7 within 1e-3, relative above 1; column 8, fps, is not
# compared); then
# both stopped at SHORT frames and resumed by the same command to FULL, again equal. Keep the
# runs short: Adam turns the rounding differences of near-zero gradients into full-size steps,
# so after a few updates a sampled action flips and the runs part (as two runs of one
# process would with a different summation order). The convolutions' Winograd F(4x4) weight
# gradient rounds about 3x coarser than F(2x2)'s did: the skill network's losses differed by
# 1.8e-4 after three updates on 1 and 2 processes, and by 4e-3 in another run where an action
# had flipped, so the losses are compared within 1e-3 and the baseline's runs are two updates
# long (tests/mpi/CMakeLists.txt).
#   equal_runs.sh MPIEXEC SHORT FULL -- PROGRAM ARGS...   (MPIEXEC empty: no MPI, skipped)
# The command must take --frames N and --out DIR after ARGS and write DIR/eval.csv.
set -euo pipefail
mpiexec=$1
short=$2
full=$3
shift 4
if [ -z "$mpiexec" ]; then
  echo "skipped: this build has no MPI (install libopenmpi-dev and reconfigure: VLMHRL_MPI)"
  exit 77
fi
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# Two processes on this machine: shared memory only; root is allowed (CI runs as root).
launch=("$mpiexec" -np 2 --oversubscribe --bind-to none --mca btl self,vader
        --mca btl_vader_single_copy_mechanism none)
[ "$(id -u)" -eq 0 ] && launch+=(--allow-run-as-root)

run() {  # run NAME FRAMES [launcher...]
  local name=$1 frames=$2
  shift 2
  if ! "$@" "${cmd[@]}" --frames "$frames" --out "$work/$name" >>"$work/$name.log" 2>&1; then
    echo "FAIL: $name"
    cat "$work/$name.log"
    exit 1
  fi
}
cmd=("$@")
run one "$full"
run two "$full" "${launch[@]}"
run one-resumed "$short"
run one-resumed "$full"
run two-resumed "$short" "${launch[@]}"
run two-resumed "$full" "${launch[@]}"
grep -q "resumed" "$work/two-resumed.log" || { echo "FAIL: the second segment did not resume"; \
  cat "$work/two-resumed.log"; exit 1; }

compare() {  # compare A B NAME
  awk -F, -v name="$3" '
    NR == FNR { a[FNR] = $0; n = FNR; next }
    {
      if (!(FNR in a)) { print name ": extra row " FNR; bad = 1; next }
      split(a[FNR], x, ",")
      for (c = 1; c <= NF; ++c) {
        if (c == 8) continue
        if (c >= 5 && c <= 7) {
          d = x[c] - $c; if (d < 0) d = -d
          s = x[c] < 0 ? -x[c] : x[c]; if (s < 1) s = 1
          if (d > 1e-3 * s) { print name ": row " FNR " column " c ": " x[c] " vs " $c; bad = 1 }
        } else if (x[c] != $c) { print name ": row " FNR " column " c ": " x[c] " vs " $c; bad = 1 }
      }
      m = FNR
    }
    END {
      if (m != n) { print name ": " m " rows against " n; bad = 1 }
      if (n < 2) { print name ": only " n " rows"; bad = 1 }
      exit bad
    }' "$1" "$2"
}
compare "$work/one/eval.csv" "$work/two/eval.csv" "two processes"
compare "$work/one-resumed/eval.csv" "$work/two-resumed/eval.csv" "two processes, resumed"
# Process 0 alone writes: one header.
[ "$(grep -c '^frames,' "$work/two/eval.csv")" -eq 1 ] || { echo "FAIL: several headers"; exit 1; }
echo "ok: $(($(wc -l <"$work/one/eval.csv") - 1)) evaluations equal on 1 and 2 processes"
cat "$work/one/eval.csv"
