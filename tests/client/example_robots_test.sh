#!/usr/bin/env bash
# The example robots of docs/robots.md, as a robot team runs them: the server loads the task
# file client/examples/parcel-tasks.json and lists SortParcel; a REPORTED job is started with
# the CLI; the C++ example robot plays episodes sending camera frames, and the job learns from
# its reports alone and publishes; the Python (grpcio) robot plays against the new policy.
#   example_robots_test.sh SOURCE_DIR SERVER_BIN CLI_BIN ROBOT_BIN
set -euo pipefail
SRC=$1
SERVER=$2
CLI=$3
ROBOT=$4
source "$(dirname "$0")/server_fixture.sh"

start_server "$SERVER" --task-file "$SRC/client/examples/parcel-tasks.json"

"$CLI" --server "$address" info > "$work/info.txt" 2>&1 || fail "info: $(cat "$work/info.txt")"
grep -q "SortParcel" "$work/info.txt" || fail "info does not list SortParcel: $(cat "$work/info.txt")"

"$CLI" --server "$address" train --target high-level --level SortParcel --source reported \
  --frames 150 --episodes-per-iteration 8 --minibatch-episodes 8 --lr 0.001 \
  --publish-during-training --detach > "$work/train.txt" 2>&1 || fail "train: $(cat "$work/train.txt")"
job=$(grep -oE 'job-[A-Za-z0-9_-]+' "$work/train.txt" | head -1)
[ -n "$job" ] || fail "no job id in: $(cat "$work/train.txt")"

# The job learns from episodes reported after it starts listening.
for _ in $(seq 300); do
  "$CLI" --server "$address" --json jobs 2> /dev/null | grep -q "waiting for reported episodes" && break
  sleep 0.1
done
# The robot plays rounds of episodes until the job has learned its frames from them.
state=
for round in $(seq 30); do
  "$ROBOT" --server "$address" --episodes 20 --seed "$round" > "$work/robot.txt" 2>&1 ||
    { cat "$work/robot.txt"; fail "the C++ robot"; }
  grep -q "task SortParcel: 3 subgoals, 56x56 images" "$work/robot.txt" ||
    { cat "$work/robot.txt"; fail "the C++ robot did not find the task"; }
  grep -qE "^episodes 20, reports [0-9]+" "$work/robot.txt" ||
    { cat "$work/robot.txt"; fail "the C++ robot did not finish its episodes"; }
  state=$("$CLI" --server "$address" jobs 2>&1 | grep "$job" || true)
  case "$state" in *SUCCEEDED* | *FAILED* | *CANCELLED*) break ;; esac
done
case "$state" in *SUCCEEDED*) ;; *) fail "the job did not succeed: $state" ;; esac
"$CLI" --server "$address" info > "$work/info2.txt" 2>&1
before=$(grep -A3 "SortParcel" "$work/info.txt" | grep -oE 'v[0-9]+' | head -1)
after=$(grep -A3 "SortParcel" "$work/info2.txt" | grep -oE 'v[0-9]+' | head -1)
[ -n "$after" ] && [ "$after" != "$before" ] ||
  { cat "$work/info2.txt"; fail "SortParcel still served by $before"; }

gen="$work/gen"
mkdir -p "$gen"
protoc -I"$SRC/proto" --python_out="$gen" --grpc_out="$gen" \
  --plugin=protoc-gen-grpc="$(command -v grpc_python_plugin)" "$SRC/proto/vlmhrl/v1/subgoal.proto" ||
  fail "protoc could not generate the Python stubs"
# Debian's python3 holds python3-grpcio (scripts/setup.sh); another python3 may come first on PATH.
py=/usr/bin/python3
[ -x "$py" ] || py=python3
PYTHONPATH="$gen" "$py" "$SRC/client/examples/parcel_robot.py" --server "$address" \
  --episodes 5 > "$work/py.txt" 2>&1 || { cat "$work/py.txt"; fail "the Python robot"; }
grep -q "declared True, goals \['sort the parcel'\], 56x56 images" "$work/py.txt" ||
  { cat "$work/py.txt"; fail "the Python robot did not find the task"; }
grep -q "^episodes 5, sorted right" "$work/py.txt" || { cat "$work/py.txt"; fail "Python episodes"; }
stop_server
echo "example robots: $(tail -1 "$work/robot.txt") (C++); $(tail -1 "$work/py.txt") (Python);" \
  "SortParcel $before -> $after"
