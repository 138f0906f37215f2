#!/usr/bin/env bash
# Trains the six skills on their basic levels, two lanes in parallel (one thread each, nice 5),
# and copies nothing: finished weights are out/skills/<Skill>/final.safetensors. Safe to
# re-run: every job resumes from out/skills/<Skill>/state.safetensors, and a finished job
# (target reached) returns at once. Logs: out/skills/<Skill>.log.
#   skills/train_all.sh                    # defaults below
#   FRAMES=3000000 skills/train_all.sh     # a bigger budget continues unfinished skills
set -u
cd "$(dirname "$0")/.."
BIN=${BIN:-build-skills/skills/vlmhrl-skills}
FRAMES=${FRAMES:-1500000}
BC_FRAMES=${BC_FRAMES:-$FRAMES}
THREADS=${THREADS:-1}
EXTRA=${EXTRA:-}
mkdir -p out/skills
lane() {
  for skill in "$@"; do
    echo "=== $(date -u +%FT%TZ) start $skill (frames $FRAMES, bc $BC_FRAMES)" >> "out/skills/$skill.log"
    nice -n 5 "$BIN" --threads "$THREADS" train --skill "$skill" --frames "$FRAMES" \
      --bc-frames "$BC_FRAMES" $EXTRA >> "out/skills/$skill.log" 2>&1
    echo "=== $(date -u +%FT%TZ) exit $? $skill" >> "out/skills/$skill.log"
  done
}
if [ "${LANES:-2}" = 1 ]; then
  lane OpenDoor PassDoor GoTo OpenBox Pickup DropNextTo
else
  lane OpenDoor GoTo DropNextTo &
  lane PassDoor OpenBox Pickup &
  wait
fi
