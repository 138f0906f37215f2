#!/usr/bin/env bash
# Checks that docker/Dockerfile's ENTRYPOINT runs vlmhrl-server with flags it accepts: the
# ENTRYPOINT's arguments are passed to the built binary with --print-config (which resolves
# and validates the configuration, then exits without opening anything), and the printed
# configuration must carry the container's listen address, database and policy.
#   tests/server/dockerfile_flags_test.sh SERVER_BIN DOCKERFILE
set -euo pipefail
SERVER_BIN=$1
DOCKERFILE=$2
# The last ENTRYPOINT (the default target's, the server), continuation lines joined.
mapfile -t argv < <(python3 - "$DOCKERFILE" <<'PY'
import json, re, sys
text = re.sub(r"\\\n", " ", open(sys.argv[1]).read())
last = [l for l in text.splitlines() if l.startswith("ENTRYPOINT")][-1]
for a in json.loads(last[len("ENTRYPOINT"):]): print(a)
PY
)
[ "${argv[0]}" = "vlmhrl-server" ] || { echo "ENTRYPOINT does not run vlmhrl-server: ${argv[0]}"; exit 1; }
# A non-loopback listen address needs the admin token: the container gets it from the
# environment, and the printed configuration must not show it.
if "$SERVER_BIN" "${argv[@]:1}" --print-config > /dev/null 2>&1; then
  echo "ENTRYPOINT starts on a non-loopback address without an admin token"; exit 1
fi
out=$(VLMHRL_ADMIN_TOKEN=s3cret-token "$SERVER_BIN" "${argv[@]:1}" --print-config)
if grep -qF 's3cret-token' <<< "$out"; then echo "the printed configuration shows the token"; exit 1; fi
grep -qF '"admin_token": "<redacted>"' <<< "$out" || { echo "the token was not taken"; exit 1; }
for want in '"listen": "0.0.0.0:50051"' '"metrics_listen": "0.0.0.0:9464"' \
            '"db_path": "/var/lib/vlmhrl/vlmhrl.db"' '"policy": "flamingo"' \
            '"assets_dir": "/usr/local/share/vlmhrl/model-assets/gpt2"'; do
  grep -qF "$want" <<< "$out" || { echo "resolved config lacks $want:"; echo "$out"; exit 1; }
done
echo "Dockerfile ENTRYPOINT flags parse: ${argv[*]:1}"
