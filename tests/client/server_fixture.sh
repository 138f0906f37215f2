# Sourced by the client tests that drive the real binaries: a scratch folder ($work, kept when
# KEEP is set), fail MESSAGE (prints the server log's tail and exits 1), and
# start_server SERVER_BIN [FLAGS...], which starts a server on a free loopback port with its
# data under $work and sets $pid and $address; stop_server stops it and checks its exit status.
work=$(mktemp -d)
pid=
cleanup() { [ -n "$pid" ] && kill "$pid" 2> /dev/null || true; [ -n "${KEEP:-}" ] || rm -rf "$work"; }
trap cleanup EXIT
fail() { echo "FAIL: $*"; [ -f "$work/server.log" ] && tail -5 "$work/server.log"; exit 1; }

start_server() {
  local bin=$1
  shift
  "$bin" --listen 127.0.0.1:0 --metrics-listen "" --db "$work/data/vlmhrl.db" \
    --checkpoint-dir "$work/data/checkpoints" --address-file "$work/address" "$@" \
    > "$work/server.log" 2>&1 &
  pid=$!
  for _ in $(seq 300); do [ -s "$work/address" ] && break; sleep 0.1; done
  [ -s "$work/address" ] || fail "the server did not start"
  address=$(cat "$work/address")
}

stop_server() {
  kill -TERM "$pid"
  wait "$pid" || fail "server exit status $?"
  pid=
}
