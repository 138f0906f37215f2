#!/usr/bin/env bash
# A bounded soak of the real server: 64 simulated robots (vlmhrl-agent, oracle skills) play
# DiscoverHiddenBallBlueBoxR2 against it for SOAK_SECONDS (default 600); the server is killed
# with SIGKILL twice (at 1/3 and 2/3 of the time) and restarted on the same data while the
# agents retry. At the end every report an agent saw acknowledged must be in the database.
#   scripts/soak.sh [BUILD_DIR]        (default build; SOAK_SECONDS, SOAK_AGENTS override)
# Prints RSS of the server every 10 s, then acknowledged vs stored reports, errors by code and
# the verdict; exits non-zero if an acknowledged report is missing.
set -euo pipefail
BUILD=${1:-build}
SECONDS_TOTAL=${SOAK_SECONDS:-600}
AGENTS=${SOAK_AGENTS:-64}
PORT=${SOAK_PORT:-50571}
ADDR=127.0.0.1:$PORT
SERVER_BIN=$BUILD/server/vlmhrl-server
AGENT_BIN=$BUILD/client/vlmhrl-agent
CLI_BIN=$BUILD/client/vlmhrl
for b in "$SERVER_BIN" "$AGENT_BIN" "$CLI_BIN"; do
  [ -x "$b" ] || { echo "soak: $b is missing; build first (make build)" >&2; exit 2; }
done
command -v sqlite3 > /dev/null || { echo "soak: sqlite3 is missing (scripts/setup.sh installs it)" >&2; exit 2; }
OUT=$(mktemp -d /tmp/vlmhrl-soak.XXXXXX)
DB=$OUT/soak.db
ACK=$OUT/acks.txt
START=$(date +%s)
elapsed() { echo $(( $(date +%s) - START )); }

SERVER_PID=
start_server() {
  "$SERVER_BIN" --listen "$ADDR" --metrics-listen "" --db "$DB" --checkpoint-dir "$OUT/ck" \
    --policy flamingo --default-history-mode abstract --log-level warn \
    >> "$OUT/server.stdout" 2>> "$OUT/server.log" &
  SERVER_PID=$!
  for _ in $(seq 1 300); do
    "$CLI_BIN" --server "$ADDR" health > /dev/null 2>&1 && return 0
    kill -0 "$SERVER_PID" 2> /dev/null || { echo "soak: the server exited; see $OUT/server.log" >&2; exit 1; }
    sleep 0.1
  done
  echo "soak: the server did not become ready" >&2
  exit 1
}
cleanup() {
  [ -n "$SERVER_PID" ] && kill "$SERVER_PID" 2> /dev/null || true
  [ -n "${AGENT_PID:-}" ] && kill "$AGENT_PID" 2> /dev/null || true
}
trap cleanup EXIT

echo "soak: $AGENTS agents for $SECONDS_TOTAL s against $ADDR, SIGKILL at 1/3 and 2/3; output in $OUT"
echo "cpu: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //')"
start_server
# More episodes than the time allows; the agents are stopped at the end. --retry-s covers a
# restart, so a kill costs retries, not errors.
"$AGENT_BIN" --server "$ADDR" --level DiscoverHiddenBallBlueBoxR2 --episodes 1000000 \
  --concurrency "$AGENTS" --history abstract --retry-s 60 --ack-log "$ACK" \
  > "$OUT/agent.stdout" 2> "$OUT/agent.log" &
AGENT_PID=$!

kills=0
next_kill=$(( SECONDS_TOTAL / 3 ))
peak_rss=0
while [ "$(elapsed)" -lt "$SECONDS_TOTAL" ]; do
  sleep 10
  rss=$(awk '/VmRSS/ {print $2}' "/proc/$SERVER_PID/status" 2> /dev/null || echo 0)
  [ "$rss" -gt "$peak_rss" ] && peak_rss=$rss
  acked=$(wc -l < "$ACK" 2> /dev/null || echo 0)
  printf 'soak: [%4ds] server RSS %6.1f MiB, %7d reports acknowledged\n' "$(elapsed)" \
    "$(awk -v k="$rss" 'BEGIN {print k / 1024}')" "$acked"
  if [ "$kills" -lt 2 ] && [ "$(elapsed)" -ge "$next_kill" ]; then
    kill -9 "$SERVER_PID"
    wait "$SERVER_PID" 2> /dev/null || true
    kills=$((kills + 1))
    echo "soak: [$(elapsed)s] SIGKILL $kills; restarting on the same database"
    start_server
    next_kill=$(( SECONDS_TOTAL * (kills + 1) / 3 ))
  fi
done
kill "$AGENT_PID" 2> /dev/null || true
wait "$AGENT_PID" 2> /dev/null || true
AGENT_PID=
kill "$SERVER_PID"
wait "$SERVER_PID" 2> /dev/null || true
SERVER_PID=

sort -u "$ACK" > "$OUT/acked.sorted"
sqlite3 -separator ' ' "$DB" "SELECT run_id, episode_id, subgoal_seq FROM reports" | sort -u > "$OUT/stored.sorted"
acked=$(wc -l < "$OUT/acked.sorted")
stored=$(wc -l < "$OUT/stored.sorted")
lost=$(comm -23 "$OUT/acked.sorted" "$OUT/stored.sorted" | wc -l)
echo "soak: $(elapsed) s, $kills SIGKILLs, server peak RSS $(awk -v k="$peak_rss" 'BEGIN {printf "%.1f", k / 1024}') MiB"
echo "soak: reports acknowledged $acked, stored $stored, acknowledged but not stored $lost"
echo "soak: agent errors by code:"
grep -o 'error: [A-Za-z]* [A-Z_]*' "$OUT/agent.log" | sort | uniq -c | sed 's/^/  /' || true
grep -q 'error:' "$OUT/agent.log" || echo "  none"
if [ "$lost" -ne 0 ]; then
  echo "soak: FAILED: acknowledged reports were lost"
  exit 1
fi
echo "soak: OK: nothing acknowledged was lost"
