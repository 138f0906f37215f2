#!/usr/bin/env bash
# Trains the six skills on their basic levels one after the other (one process, one thread:
# the build machine has two shared cores), imitation (DAgger from the env expert) first.
# Every job stops once a periodic evaluation and a 1000-episode confirmation both reach the
# target (96%), or when its frame budget is spent. Safe to re-run: every job resumes from
# out/skills/<Skill>/state.safetensors, and a finished job returns at once.
# Finished weights: out/skills/<Skill>/final.safetensors (copy them to skills/pretrained/
# after `vlmhrl-skills eval --skill <Skill> --weights ... --episodes 1000`). Logs:
# out/skills/<Skill>.log.
#   skills/train_all.sh                      # defaults below
#   SKILLS="GoTo Pickup" skills/train_all.sh # a subset, in this order
#   FRAMES=3000000 skills/train_all.sh       # a bigger budget continues unfinished skills
set -u
cd "$(dirname "$0")/.."
BIN=${BIN:-build-skills/skills/vlmhrl-skills}
FRAMES=${FRAMES:-1500000}
BC_FRAMES=${BC_FRAMES:-$FRAMES}
BC_EXPERT_FRAMES=${BC_EXPERT_FRAMES:-100000}
THREADS=${THREADS:-1}
SKILLS=${SKILLS:-GoTo Pickup OpenDoor OpenBox DropNextTo PassDoor}
EXTRA=${EXTRA:-}
mkdir -p out/skills
for skill in $SKILLS; do
  echo "=== $(date -u +%FT%TZ) start $skill (frames $FRAMES, bc $BC_FRAMES)" >> "out/skills/$skill.log"
  "$BIN" --threads "$THREADS" train --skill "$skill" --frames "$FRAMES" --bc-frames "$BC_FRAMES" \
    --bc-expert-frames "$BC_EXPERT_FRAMES" $EXTRA >> "out/skills/$skill.log" 2>&1
  echo "=== $(date -u +%FT%TZ) exit $? $skill" >> "out/skills/$skill.log"
done
