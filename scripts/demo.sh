#!/usr/bin/env bash
# The end-to-end demo behind `make demo`, run on an already built tree:
#   scripts/demo.sh [BUILD_DIR]        (default: build)
# What it does (see docs/demo.md for what is learned and what is oracle):
#   1. starts vlmhrl-server on loopback serving the Flamingo high-level policy (model `small`,
#      untrained, version 1) for the three testing levels and the shipped skills (RunSkill);
#   2. evaluates it: simulated agents (vlmhrl-agent, 2 concurrent) play greedy episodes of
#      DiscoverHiddenBallBlueBoxR2 through ProposeSubgoal/ReportSubgoalResult, running the
#      shipped skill networks (skills/pretrained/) locally; records episode 0 as a GIF;
#   3. starts a HIGH_LEVEL training job through the CLI with source REPORTED: while agents
#      keep playing sampled episodes and reporting them, the server runs PPO on those reports
#      and publishes each update, which the agents pick up without a restart;
#   4. evaluates the trained version with the same greedy episodes;
#   5. stops the server with SIGTERM (graceful: exit code 0).
# When the level needs a skill that is not shipped, the skills fall back to the env's
# privileged expert (oracle) and the summary says so.
# Outputs go to out/demo/. Environment: VLMHRL_DEMO_LEVEL (default
# DiscoverHiddenBallBlueBoxR2), VLMHRL_DEMO_SKILLS (pretrained | oracle; default pretrained
# when the level's skills are shipped), VLMHRL_DEMO_SOURCE (reported | simulated; default
# reported), VLMHRL_DEMO_FRAMES (training frames, default 6000), VLMHRL_DEMO_EPISODES
# (default 40), VLMHRL_DEMO_PORT (default 50071), VLMHRL_DEMO_MODEL_SEED (default 2),
# VLMHRL_DEMO_SKILLS_DIR (the skill networks' folder, default skills/pretrained; another
# folder, e.g. one holding a partial skill, makes the pretrained branch run with it).
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD=${1:-build}
OUT=out/demo
LEVEL=${VLMHRL_DEMO_LEVEL:-DiscoverHiddenBallBlueBoxR2}
SOURCE=${VLMHRL_DEMO_SOURCE:-reported}
FRAMES=${VLMHRL_DEMO_FRAMES:-6000}
EPISODES=${VLMHRL_DEMO_EPISODES:-40}
PORT=${VLMHRL_DEMO_PORT:-50071}
# The untrained policy's weights. Seed 1's greedy policy happens to open the box first and
# solves DiscoverHiddenBallBlueBoxR2 untrained (nothing to learn); seed 2's fails every episode.
# (A REPORTED job starts from the served policy's weights whatever its own seed.)
MODEL_SEED=${VLMHRL_DEMO_MODEL_SEED:-2}
SKILLS_DIR=${VLMHRL_DEMO_SKILLS_DIR:-skills/pretrained}
ADDR=127.0.0.1:$PORT
SERVER_BIN=$BUILD/server/vlmhrl-server
CLI_BIN=$BUILD/client/vlmhrl
AGENT_BIN=$BUILD/client/vlmhrl-agent
for b in "$SERVER_BIN" "$CLI_BIN" "$AGENT_BIN"; do
  [ -x "$b" ] || { echo "demo: $b is missing; run 'make build' first" >&2; exit 1; }
done
# The skills each testing level's subgoals need (env/ levels, docs/design/environment.md §8).
case "$LEVEL" in
  DiscoverHiddenBallBlueBoxR2) NEEDED="OpenBox Pickup" ;;
  GoToBallNeighborOpenRoomR2) NEEDED="PassDoor GoTo" ;;
  MoveToNeighborClosedRoomR2) NEEDED="OpenDoor PassDoor Pickup DropNextTo" ;;
  *) NEEDED="" ;;
esac
MISSING=""
for s in $NEEDED; do [ -f "$SKILLS_DIR/$s.safetensors" ] || MISSING="$MISSING $s"; done
if [ -z "${VLMHRL_DEMO_SKILLS:-}" ]; then
  if [ -n "$NEEDED" ] && [ -z "$MISSING" ]; then SKILLS=pretrained; else SKILLS=oracle; fi
else
  SKILLS=$VLMHRL_DEMO_SKILLS
fi
case "$SKILLS" in
  pretrained) SKILLS_TEXT="the skill networks of $SKILLS_DIR/ ($NEEDED)" ;;
  oracle) SKILLS_TEXT="the env's privileged expert (oracle)${MISSING:+; not shipped:$MISSING}" ;;
  *) echo "demo: VLMHRL_DEMO_SKILLS must be pretrained or oracle" >&2; exit 1 ;;
esac
mkdir -p "$OUT"
rm -rf "$OUT/demo.db" "$OUT/demo.db-wal" "$OUT/demo.db-shm" "$OUT/checkpoints"
START=$(date +%s)

step() { printf '\n== [%3ds] %s\n' "$(( $(date +%s) - START ))" "$*"; }
CLI() { "$CLI_BIN" --server "$ADDR" "$@"; }

step "1. vlmhrl-server on $ADDR: Flamingo policy (small, untrained, seed $MODEL_SEED), skills: $SKILLS_TEXT"
"$SERVER_BIN" --listen "$ADDR" --metrics-listen "" --db "$OUT/demo.db" \
  --checkpoint-dir "$OUT/checkpoints" --policy flamingo --model-preset small --model-seed "$MODEL_SEED" \
  --skills "$SKILLS" --skills-dir "$SKILLS_DIR" --log-level info > "$OUT/server.stdout" 2> "$OUT/server.log" &
SERVER_PID=$!
cleanup() { kill "$SERVER_PID" 2>/dev/null || true; }
trap cleanup EXIT
for _ in $(seq 1 100); do
  CLI health > /dev/null 2>&1 && break
  kill -0 "$SERVER_PID" 2>/dev/null || { echo "demo: the server exited; see $OUT/server.log" >&2; exit 1; }
  sleep 0.2
done
CLI health
CLI info > "$OUT/info.txt"
head -5 "$OUT/info.txt"

step "2. Before training: $EPISODES greedy evaluation episodes of $LEVEL (policy v1)"
"$AGENT_BIN" --server "$ADDR" --level "$LEVEL" --episodes "$EPISODES" --concurrency 2 \
  --skills "$SKILLS" --skills-dir "$SKILLS_DIR" --seed 5000 --greedy --eval --quiet --record "$OUT/before.gif" | tee "$OUT/before.txt"

if [ "$SOURCE" = reported ]; then
  step "3. Training the high-level policy through the CLI from the agents' reports ($FRAMES frames, PPO)"
else
  step "3. Training the high-level policy through the CLI on simulated episodes ($FRAMES frames, PPO)"
fi
# Agents keep playing sampled (training) episodes while the job runs and policies swap; a
# REPORTED job learns from exactly these reports.
rm -f "$OUT/.train-done" "$OUT/during.txt" "$OUT/during.log"
(
  i=0
  while [ ! -e "$OUT/.train-done" ]; do
    "$AGENT_BIN" --server "$ADDR" --level "$LEVEL" --episodes 8 --concurrency 2 \
      --skills "$SKILLS" --skills-dir "$SKILLS_DIR" --seed $(( 9000 + 8 * i )) --quiet >> "$OUT/during.txt" \
      2>> "$OUT/during.log" || true
    i=$(( i + 1 ))
  done
) &
AGENTS_PID=$!
if [ "$SOURCE" = reported ]; then
  CLI train --target high-level --level "$LEVEL" --source reported --history-mode abstract \
    --frames "$FRAMES" --lr 1e-4 --episodes-per-iteration 4 --minibatch-episodes 4 --epochs 4 \
    --seed "$MODEL_SEED" --publish-during-training --label demo | tee "$OUT/train.txt"
else
  CLI train --target high-level --level "$LEVEL" --source simulated --history-mode abstract \
    --frames "$FRAMES" --lr 1e-4 --episodes-per-iteration 4 --minibatch-episodes 4 --epochs 4 \
    --eval-interval-frames "$(( FRAMES / 3 ))" --eval-episodes 20 --seed "$MODEL_SEED" \
    --publish-during-training --label demo | tee "$OUT/train.txt"
fi
touch "$OUT/.train-done"
wait "$AGENTS_PID" || true
rm -f "$OUT/.train-done"
if [ "$SOURCE" = reported ]; then
  echo "agents that played during training, 8 sampled episodes per line (the job learned from"
  echo "their reports; policy_version shows each published update reaching them):"
else
  echo "agents that played during training, 8 episodes per line (their reports are stored;"
  echo "the job does not learn from them: it simulates its own episodes):"
fi
cat "$OUT/during.txt"
CLI jobs

step "4. After training: the same $EPISODES greedy evaluation episodes (newest policy)"
"$AGENT_BIN" --server "$ADDR" --level "$LEVEL" --episodes "$EPISODES" --concurrency 2 \
  --skills "$SKILLS" --skills-dir "$SKILLS_DIR" --seed 5000 --greedy --eval --quiet --record "$OUT/after.gif" | tee "$OUT/after.txt"

step "5. Graceful stop (SIGTERM)"
kill -TERM "$SERVER_PID"
CODE=0
wait "$SERVER_PID" || CODE=$?
trap - EXIT
echo "server exit code $CODE; log: $OUT/server.log"
[ "$CODE" -eq 0 ] || { echo "demo: the server did not stop cleanly" >&2; exit 1; }

field() { sed -n "s/.*$1 \([0-9.]*\).*/\1/p" "$2"; }
# The two evaluations as an eval.csv (the trainers' layout) that `vlmhrl-train plot` draws.
TRAINED=$(sed -n 's/.*\] *\([0-9]*\)\/[0-9]* frames.*/\1/p' "$OUT/train.txt" | tail -1)
{
  echo "frames,return_mean,return_std,success_rate"
  echo "0,$(field mean_return "$OUT/before.txt"),$(field return_std "$OUT/before.txt"),$(field success_rate "$OUT/before.txt")"
  echo "${TRAINED:-$FRAMES},$(field mean_return "$OUT/after.txt"),$(field return_std "$OUT/after.txt"),$(field success_rate "$OUT/after.txt")"
} > "$OUT/eval.csv"
PLOT_BIN=$BUILD/agent/vlmhrl-train
if [ -x "$PLOT_BIN" ]; then
  "$PLOT_BIN" plot --csv "$OUT/eval.csv" --label "VLM-HRL ($SKILLS skills)" \
    --title "demo: $LEVEL, $EPISODES greedy episodes before and after training" \
    --out "$OUT/eval.png" > /dev/null
fi
printf '\n== summary (%ds)\n' "$(( $(date +%s) - START ))"
printf '  before (v1, untrained):  success %s  mean return %s\n' \
  "$(field success_rate "$OUT/before.txt")" "$(field mean_return "$OUT/before.txt")"
AFTER_V=$(field policy_version "$OUT/after.txt")
if [ "$AFTER_V" = "1" ]; then
  printf '  after  (still v1: no evaluation during training beat the untrained policy, so the\n'
  printf '          keep-the-best rule published nothing):  success %s  mean return %s\n' \
    "$(field success_rate "$OUT/after.txt")" "$(field mean_return "$OUT/after.txt")"
else
  printf '  after  (v%s, trained):   success %s  mean return %s\n' "$AFTER_V" \
    "$(field success_rate "$OUT/after.txt")" "$(field mean_return "$OUT/after.txt")"
fi
echo "  skills: $SKILLS_TEXT, the same in both; only the high-level policy learned."
if [ "$SOURCE" = reported ]; then
  echo "  GIFs: $OUT/before.gif $OUT/after.gif; training lines: $OUT/train.txt"
  echo "  evaluations: $OUT/eval.csv, drawn in $OUT/eval.png (vlmhrl-train plot --csv $OUT/eval.csv)"
else
  echo "  GIFs: $OUT/before.gif $OUT/after.gif; training curve: $OUT/checkpoints/job-000001/eval.csv"
fi
