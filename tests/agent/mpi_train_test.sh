#!/usr/bin/env bash
# `mpirun -np 2 vlmhrl-train hrl` against the same command on one process: the same episodes
# (the evaluation and training columns of eval.csv equal), the same updates up to the order of
# the gradient additions (the loss columns within 1e-4), and a stopped two-process run that
# resumes to the same curve. Usage: mpi_train_test.sh VLMHRL_TRAIN MPIEXEC (empty: no MPI).
set -euo pipefail
train=$1
mpiexec=${2:-}
if [ -z "$mpiexec" ]; then
  echo "skipped: this build has no MPI (install libopenmpi-dev and reconfigure: VLMHRL_MPI)"
  exit 77
fi
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# Two processes on this machine: loopback and shared memory only; root is allowed in CI.
launch=("$mpiexec" -np 2 --oversubscribe --bind-to none --mca btl self,vader
        --mca btl_vader_single_copy_mechanism none)
[ "$(id -u)" -eq 0 ] && launch+=(--allow-run-as-root)

args=(hrl --level DiscoverHiddenBallBlueBoxR2 --lm small --skills pretrained --seed 3
      --episodes 4 --minibatch 2 --epochs 2 --eval-interval 150 --eval-episodes 5 --threads 1
      --checkpoint-seconds 0)

"$train" "${args[@]}" --frames 450 --out "$work/one" > "$work/one.log" 2>&1 ||
  { cat "$work/one.log"; exit 1; }
"${launch[@]}" "$train" "${args[@]}" --frames 450 --out "$work/two" > "$work/two.log" 2>&1 ||
  { cat "$work/two.log"; exit 1; }
grep -q "2 MPI processes" "$work/two.log" || { echo "two.log does not name 2 MPI processes"; \
  cat "$work/two.log"; exit 1; }
# Stopped at 150 frames, then resumed to 450 by the same command.
"${launch[@]}" "$train" "${args[@]}" --frames 150 --out "$work/resumed" > "$work/r1.log" 2>&1 ||
  { cat "$work/r1.log"; exit 1; }
"${launch[@]}" "$train" "${args[@]}" --frames 450 --out "$work/resumed" > "$work/r2.log" 2>&1 ||
  { cat "$work/r2.log"; exit 1; }
grep -q "resumed" "$work/r2.log" || { echo "the second segment did not resume"; \
  cat "$work/r2.log"; exit 1; }

# Columns: 1 frames, 2-4 evaluation, 5-7 loss terms, 8 fps (skipped), 9-14 episodes.
compare() {
  awk -F, -v name="$2" '
    NR == FNR { a[FNR] = $0; n = FNR; next }
    {
      if (!(FNR in a)) { print name ": extra row " FNR; bad = 1; next }
      split(a[FNR], x, ",")
      for (c = 1; c <= NF; ++c) {
        if (c == 8) continue
        if (c >= 5 && c <= 7) {
          d = x[c] - $c; if (d < 0) d = -d
          if (d > 1e-4) { print name ": row " FNR " column " c ": " x[c] " vs " $c; bad = 1 }
        } else if (x[c] != $c) { print name ": row " FNR " column " c ": " x[c] " vs " $c; bad = 1 }
      }
      m = FNR
    }
    END {
      if (m != n) { print name ": " m " rows against " n; bad = 1 }
      if (n < 3) { print name ": only " n " rows"; bad = 1 }
      exit bad
    }' "$1" "$3"
}
compare "$work/one/eval.csv" "two processes" "$work/two/eval.csv"
compare "$work/one/eval.csv" "two processes, resumed" "$work/resumed/eval.csv"
# Process 0 alone writes: one header, no file from another rank.
[ "$(grep -c '^frames,' "$work/two/eval.csv")" -eq 1 ]
echo "ok: $(($(wc -l < "$work/one/eval.csv") - 1)) evaluations equal on 1 and 2 processes"
cat "$work/one/eval.csv"
