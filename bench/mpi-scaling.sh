#!/usr/bin/env bash
# Frames per second of one training run on 1 and on 2 MPI processes (docs/scale-out.md), the
# same command otherwise, one engine thread per process, evaluations excluded; needs the cores
# free (each process takes one):
# - HRL: the matrix's settings (small, abstract, shipped skills, N=4 M=4 K=4) on
#   DiscoverHiddenBallBlueBoxR2;
# - the baseline (PPO on the skill network, 16 environments x 40 steps per update, 640-frame
#   minibatches) on GoToBallNeighborOpenRoomR2.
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
echo "HRL, N=$episodes M=$minibatch"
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

echo "baseline"
echo "processes  frames  train_seconds  frames_per_second"
base=(--threads 1 train --level GoToBallNeighborOpenRoomR2 --seed 1 --frames "$frames"
      --eval-every 100000 --eval-episodes 4)
for P in 1 2; do
  if [ "$P" -eq 1 ]; then
    "$build/skills/vlmhrl-baseline" "${base[@]}" --out "$work/b$P" > "$work/b$P.log" 2>&1
  else
    "${launch[@]}" -np "$P" "$build/skills/vlmhrl-baseline" "${base[@]}" --out "$work/b$P" \
      > "$work/b$P.log" 2>&1
  fi
  # Each update's line: 640 frames at its fps (collection + optimisation).
  awk -v P="$P" '/ppo\] frames / {
      for (i = 1; i <= NF; ++i) {
        if ($i == "frames") fr = $(i + 1)
        if ($i == "fps") t += 640 / $(i + 1)
      }
    }
    END { printf "%9d  %6d  %13.1f  %17.0f\n", P, fr, t, fr / t }' "$work/b$P.log"
done
