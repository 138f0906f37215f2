#!/usr/bin/env bash
# Runs the README's "By hand" commands exactly as written (the block between its by-hand
# markers), from a copy of the repository's layout: a scratch folder holding links to the
# build, docs/ and skills/, so that out/by-hand/ is the scratch folder's own.
#   tests/client/readme_by_hand_test.sh SOURCE_DIR BUILD_DIR
set -euo pipefail
SRC=$(cd "$1" && pwd)
BUILD=$(cd "$2" && pwd)
work=$(mktemp -d)
trap 'pkill -f "vlmhrl-server --listen 127.0.0.1:50051 --db out/by-hand" 2> /dev/null || true; rm -rf "$work"' EXIT
ln -s "$BUILD" "$work/build"
ln -s "$SRC/docs" "$work/docs"
ln -s "$SRC/skills" "$work/skills"
sed -n '/<!-- by-hand:begin -->/,/<!-- by-hand:end -->/p' "$SRC/README.md" | sed '1,2d;$d' | sed '$d' \
  > "$work/by-hand.sh"
[ -s "$work/by-hand.sh" ] || { echo "no by-hand block in README.md"; exit 1; }
cd "$work"
# Job control (%1) as in an interactive shell; every command must succeed.
if ! bash -euo pipefail -m by-hand.sh > out.txt 2>&1; then
  cat out.txt
  tail -20 out/by-hand/server.log 2> /dev/null || true
  echo "FAIL: the README's by-hand commands failed"
  exit 1
fi
cat out.txt
check() { grep -qE "$1" out.txt || { echo "FAIL: no line matching '$1'"; exit 1; }; }
check '^readiness: SERVING'
check '^task DiscoverHiddenBallBlueBoxR2'
check '^subgoal [0-9]: '
check '^stored: 1 subgoals'
check 'SUCCEEDED: (published|not published)'
check 'cancel requested'
check 'long-job'
echo "README by-hand: every command ran"
