#!/usr/bin/env bash
# vlmhrl-server at start: the address file a local client (and the container's health check)
# dials, removed at exit; and an unwritable data folder refused with a message naming the
# folder, its owner and the uid the server runs as.
#   tests/server/startup_test.sh SERVER_BIN CLI_BIN
set -euo pipefail
SERVER=$1
CLI=$2
work=$(mktemp -d)
pid=
cleanup() { [ -n "$pid" ] && kill "$pid" 2> /dev/null || true; rm -rf "$work"; }
trap cleanup EXIT
fail() { echo "FAIL: $*"; [ -f "$work/server.log" ] && tail -5 "$work/server.log"; exit 1; }

# Port 0: the kernel picks one, and only the address file tells which.
"$SERVER" --listen 127.0.0.1:0 --metrics-listen "" --policy uniform-random \
  --db "$work/data/vlmhrl.db" --checkpoint-dir "$work/data/checkpoints" \
  --address-file "$work/address" > "$work/server.log" 2>&1 &
pid=$!
for _ in $(seq 100); do [ -s "$work/address" ] && break; sleep 0.1; done
[ -s "$work/address" ] || fail "no address file"
grep -qE '^127\.0\.0\.1:[0-9]+$' "$work/address" || fail "address file holds '$(cat "$work/address")'"
out=$("$CLI" --server-file "$work/address" health) || fail "health through the address file: $out"
grep -q SERVING <<< "$out" || fail "health said: $out"
kill -TERM "$pid"
wait "$pid" || fail "server exit status $?"
pid=
[ ! -e "$work/address" ] || fail "address file left behind"
if "$CLI" --server-file "$work/address" health > "$work/cli.out" 2>&1; then fail "health without a server"; fi
grep -q "cannot read an address" "$work/cli.out" || fail "CLI said: $(cat "$work/cli.out")"

# A data folder the server's user cannot write: as root, run the server as uid 65534 on a
# root-owned folder; otherwise take our own write permission away.
mkdir -p "$work/ro"
if [ "$(id -u)" -eq 0 ]; then
  chmod 755 "$work/ro" "$work"
  run=(setpriv --reuid 65534 --regid 65534 --clear-groups "$SERVER")
  uid=65534
else
  chmod 555 "$work/ro"
  run=("$SERVER")
  uid=$(id -u)
fi
if "${run[@]}" --listen 127.0.0.1:0 --metrics-listen "" --policy uniform-random \
  --db "$work/ro/vlmhrl.db" --checkpoint-dir "$work/ro/checkpoints" > "$work/ro.log" 2>&1; then
  fail "started on an unwritable folder"
fi
for want in "$work/ro" "is not writable" "runs as uid $uid" "chown -R $uid"; do
  grep -qF "$want" "$work/ro.log" || { cat "$work/ro.log"; fail "message lacks '$want'"; }
done
chmod 755 "$work/ro"
echo "startup: address file written and removed; unwritable folder refused naming uid $uid"
