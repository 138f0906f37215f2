#!/usr/bin/env bash
# Frames per second of one HRL training run on 1 and on 2 MPI processes (docs/scale-out.md),
# the same command otherwise: the matrix's settings (small, abstract, shipped skills, N=4 M=4
# K=4) on DiscoverHiddenBallBlueBoxR2, one engine thread per process, no evaluation after the
# untrained one. Needs the cores free (each process takes one).
#   bench/mpi-scaling.sh [BUILD_DIR] [FRAMES] [EPISODES MINIBATCH]
# EPISODES and MINIBATCH (N and M, default the matrix's 4 and 4): a minibatch's episodes are
# the unit of work the processes share, so larger ones split more evenly.
set -euo pipefail
build=${1:-build}
frames=${2:-6000}
episodes=${3:-4}
minibatch=${4:-4}
train="$build/agent/vlmhrl-train"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
launch=(mpirun --oversubscribe --bind-to none --mca btl self,vader
        --mca btl_vader_single_copy_mechanism none)
[ "$(id -u)" -eq 0 ] && launch+=(--allow-run-as-root)
args=(hrl --level DiscoverHiddenBallBlueBoxR2 --lm small --skills pretrained --seed 1
      --frames "$frames" --eval-interval 100000000 --eval-episodes 4 --threads 1
      --checkpoint-seconds 100000 --episodes "$episodes" --minibatch "$minibatch")
echo "cpu: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ *//'), $(nproc) cores"
echo "N=$episodes M=$minibatch"
echo "processes  frames  train_seconds  frames_per_second"
for P in 1 2; do
  if [ "$P" -eq 1 ]; then
    "$train" "${args[@]}" --out "$work/p$P" > "$work/p$P.log" 2>&1
  else
    "${launch[@]}" -np "$P" "$train" "${args[@]}" --out "$work/p$P" > "$work/p$P.log" 2>&1
  fi
  # The trainer's own clock: collection + update seconds of every iteration.
  awk -v P="$P" '/\[hrl\] iter / {
      for (i = 1; i <= NF; ++i) {
        if ($i == "frames") { split($(i + 1), f, "/"); fr = f[1] }
        if ($i == "(collect") { c = $(i + 1); sub("s", "", c) }
        if ($i == "update") { u = $(i + 1); sub("s\\)", "", u) }
      }
      t += c + u
    }
    END { printf "%9d  %6d  %13.1f  %17.0f\n", P, fr, t, fr / t }' "$work/p$P.log"
done
