#!/usr/bin/env bash
# Checks that docker/Dockerfile's ENTRYPOINT runs vlmhrl-server with flags it accepts: the
# ENTRYPOINT's arguments are passed to the built binary with --print-config (which resolves
# and validates the configuration, then exits without opening anything), and the printed
# configuration must carry the container's listen address, database and policy.
#   tests/server/dockerfile_flags_test.sh SERVER_BIN DOCKERFILE
set -euo pipefail
SERVER_BIN=$1
DOCKERFILE=$2
# The ENTRYPOINT JSON array, continuation lines joined.
json=$(sed -n '/^ENTRYPOINT/,/\]$/p' "$DOCKERFILE" | sed 's/\\$//' | tr -d '\n' | sed 's/^ENTRYPOINT *//')
mapfile -t argv < <(python3 -c 'import json,sys; [print(a) for a in json.loads(sys.argv[1])]' "$json")
[ "${argv[0]}" = "vlmhrl-server" ] || { echo "ENTRYPOINT does not run vlmhrl-server: ${argv[0]}"; exit 1; }
out=$("$SERVER_BIN" "${argv[@]:1}" --print-config)
for want in '"listen": "0.0.0.0:50051"' '"metrics_listen": "0.0.0.0:9464"' \
            '"db_path": "/var/lib/vlmhrl/vlmhrl.db"' '"policy": "flamingo"' \
            '"assets_dir": "/usr/local/share/vlmhrl/model-assets/gpt2"'; do
  grep -qF "$want" <<< "$out" || { echo "resolved config lacks $want:"; echo "$out"; exit 1; }
done
echo "Dockerfile ENTRYPOINT flags parse: ${argv[*]:1}"
