#!/usr/bin/env bash
# The end-to-end demo behind `make demo`, run on an already built tree:
#   scripts/demo.sh [BUILD_DIR]        (default: build)
# It shows every piece that runs today, each labelled for what it is:
#   1. the BabyAI environment and its privileged expert on the three testing levels;
#   2. a rendered expert episode (GIF) with the mission captioned;
#   3. the GPT-2 tokenizer on a history line;
#   4. the subgoal server: start, health, info, a proposal, a report, clean shutdown.
# Outputs go to out/demo/. See docs/demo.md.
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD=${1:-build}
OUT=out/demo
mkdir -p "$OUT"
ENV_BIN=$BUILD/env/vlmhrl-env
MODEL_BIN=$BUILD/model/vlmhrl-model
SERVER_BIN=$BUILD/server/vlmhrl-server
CLI_BIN=$BUILD/client/vlmhrl
for b in "$ENV_BIN" "$MODEL_BIN" "$SERVER_BIN" "$CLI_BIN"; do
  [ -x "$b" ] || { echo "demo: $b is missing; run 'make build' first" >&2; exit 1; }
done

step() { printf '\n== %s\n' "$*"; }

step "1. Expert planner on the three testing levels (100 seeds each)"
for level in DiscoverHiddenBallBlueBoxR2 GoToBallNeighborOpenRoomR2 MoveToNeighborClosedRoomR2; do
  "$ENV_BIN" expert-eval --level "$level" --episodes 100
done

step "2. One expert episode rendered with its mission: $OUT/episode.gif"
"$ENV_BIN" render --level DiscoverHiddenBallBlueBoxR2 --seed 1 --policy expert --out "$OUT/episode.gif"

step "3. GPT-2 byte-level BPE token ids of a history line"
"$MODEL_BIN" tokenize "Goal: pick up the ball. Subgoal: open the blue box. Success."

step "4. Subgoal server (policy: uniform-random baseline) on loopback"
PORT=${VLMHRL_DEMO_PORT:-50071}
ADDR=127.0.0.1:$PORT
rm -f "$OUT/demo.db" "$OUT/demo.db-wal" "$OUT/demo.db-shm"
"$SERVER_BIN" --listen "$ADDR" --metrics-listen "" --db "$OUT/demo.db" \
  --checkpoint-dir "$OUT/checkpoints" --policy uniform-random --log-level warn \
  > "$OUT/server.log" 2>&1 &
SERVER_PID=$!
trap 'kill "$SERVER_PID" 2>/dev/null || true' EXIT
for _ in $(seq 1 50); do
  "$CLI_BIN" --server "$ADDR" health > /dev/null 2>&1 && break
  sleep 0.2
done
"$CLI_BIN" --server "$ADDR" health
"$CLI_BIN" --server "$ADDR" info
OBS=$(printf '%0294d' 0)
"$CLI_BIN" --server "$ADDR" propose --task DiscoverHiddenBallBlueBoxR2 --episode demo-1 \
  --goal "pick up the ball" --obs-hex "$OBS" --seed 7
kill -TERM "$SERVER_PID"
wait "$SERVER_PID" || true
trap - EXIT
echo "server stopped cleanly; its log: $OUT/server.log"
printf '\ndemo: done (outputs in %s)\n' "$OUT"
