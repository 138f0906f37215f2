#!/usr/bin/env bash
# vlmhrl-env render refuses outputs that cannot hold what was asked (an expert episode in a
# PNG, a start frame in a video, an unknown extension) with a message naming --out, and
# writes what it can.
#   tests/env/render_cli_test.sh ENV_BIN
set -euo pipefail
BIN=$1
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
expect_error() {  # expect_error WANT ARGS...
  local want=$1
  shift
  if "$BIN" render --level GoToLocalR2 --seed 1 "$@" > "$work/out.txt" 2>&1; then
    echo "FAIL: render $* succeeded"; exit 1
  fi
  grep -qF "$want" "$work/out.txt" || { echo "FAIL: render $*: $(cat "$work/out.txt")"; exit 1; }
}
expect_error "a PNG holds one frame" --policy expert --out "$work/ep.png"
expect_error "unsupported extension '.jpg'" --out "$work/x.jpg"
expect_error "add --policy expert" --out "$work/ep.gif"
[ ! -e "$work/ep.png" ] && [ ! -e "$work/x.jpg" ] || { echo "FAIL: a refused render wrote a file"; exit 1; }
"$BIN" render --level GoToLocalR2 --seed 1 --out "$work/start.png" > /dev/null
"$BIN" render --level GoToLocalR2 --seed 1 --policy expert --out "$work/ep.gif" > /dev/null
[ -s "$work/start.png" ] && [ -s "$work/ep.gif" ] || { echo "FAIL: nothing written"; exit 1; }
echo "render: refusals name --out; PNG and GIF written"
