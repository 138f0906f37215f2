#!/usr/bin/env bash
# A robot with a camera end to end, through the real binaries: a policy trained on pixels
# (vlmhrl-train hrl --observations rgb) is served; the server says it reads 56x56 images;
# vlmhrl-agent plays episodes sending PNG frames and raw RGB frames (the per-episode cache
# answering from the second proposal on); a robot sending symbolic views, or frames of another
# size, is refused naming what the policy reads.
#   camera_robot_test.sh TRAIN_BIN SERVER_BIN CLI_BIN AGENT_BIN
set -euo pipefail
TRAIN=$1
SERVER=$2
CLI=$3
AGENT=$4
source "$(dirname "$0")/server_fixture.sh"

"$TRAIN" hrl --level DiscoverHiddenBallBlueBoxR2 --skills oracle --observations rgb \
  --frames 100 --episodes 2 --minibatch 2 --epochs 1 --eval-episodes 1 --threads 1 \
  --out "$work/rgb" > "$work/train.log" 2>&1 || { cat "$work/train.log"; fail "training"; }
[ -f "$work/rgb/policy.safetensors" ] || fail "no policy"

start_server "$SERVER" --policy flamingo --model-checkpoint "$work/rgb/policy.safetensors"

"$CLI" --server "$address" info > "$work/info.txt" 2>&1 || fail "info: $(cat "$work/info.txt")"
grep -q "56x56" "$work/info.txt" || fail "info does not say 56x56 images: $(cat "$work/info.txt")"

for format in png raw; do
  "$AGENT" --server "$address" --level MoveToNeighborClosedRoomR2 --observations "$format" \
    --episodes 3 --eval > "$work/$format.log" 2>&1 || { cat "$work/$format.log"; fail "$format robot"; }
  grep -q "errors 0" "$work/$format.log" || { cat "$work/$format.log"; fail "$format: errors"; }
  grep -qE "cache_hits [1-9]" "$work/$format.log" ||
    { cat "$work/$format.log"; fail "$format: the episode cache never answered"; }
done
if "$AGENT" --server "$address" --episodes 1 --retry-s 0 > "$work/symbolic.log" 2>&1; then
  fail "a symbolic robot was served by a pixel policy"
fi
grep -q "56x56 RGB images" "$work/symbolic.log" || { cat "$work/symbolic.log"; \
  fail "the refusal does not name what the policy reads"; }
if "$AGENT" --server "$address" --observations png --image-size 28 --episodes 1 --retry-s 0 \
  > "$work/small.log" 2>&1; then
  fail "28x28 frames were served"
fi
grep -q "28x28" "$work/small.log" || { cat "$work/small.log"; fail "size refusal: no 28x28"; }
stop_server
echo "camera robot: PNG and raw frames served from a pixel policy; symbolic and 28x28 refused"
