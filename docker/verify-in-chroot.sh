#!/usr/bin/env bash
# Runs the Dockerfile's two stages in clean Debian 12 chroots, for machines without a Docker
# engine. It checks what a chroot can: the build stage's package installation and build
# from a clean tree, the runtime stage's package list (every shared library the binaries
# need resolves), the non-root user, the entrypoint's flags and the health check.
# It cannot check Docker itself (layers, COPY semantics, HEALTHCHECK timing, signals sent
# by the engine). Run as root:
#   docker/verify-in-chroot.sh [WORK_DIR]        (default /tmp/vlmhrl-chroot; ~1 GiB)
set -euo pipefail
cd "$(dirname "$0")/.."
WORK=${1:-/tmp/vlmhrl-chroot}
MIRROR=${MIRROR:-http://deb.debian.org/debian}
JOBS=${JOBS:-2}
[ "$(id -u)" -eq 0 ] || { echo "verify: run as root (debootstrap, chroot)" >&2; exit 1; }
command -v debootstrap > /dev/null || apt-get install -y -qq --no-install-recommends debootstrap

say() { printf '\n== verify: %s\n' "$*"; }
mounted=()
cleanup() {
  for m in "${mounted[@]}"; do umount -l "$m" 2> /dev/null || true; done
}
trap cleanup EXIT
prepare_root() {  # a minimal Debian 12 root with /proc and the host's DNS
  local root=$1
  if [ ! -x "$root/usr/bin/apt-get" ]; then
    debootstrap --variant=minbase bookworm "$root" "$MIRROR" > "$root.debootstrap.log" 2>&1 ||
      { tail -20 "$root.debootstrap.log" >&2; exit 1; }
  fi
  cp /etc/resolv.conf "$root/etc/resolv.conf"
  mountpoint -q "$root/proc" || { mount -t proc proc "$root/proc" && mounted+=("$root/proc"); }
}
mkdir -p "$WORK"

say "build stage: clean tree, scripts/setup.sh, build of vlmhrl-server, vlmhrl, vlmhrl-agent"
BUILD_ROOT=$WORK/build
prepare_root "$BUILD_ROOT"
rm -rf "$BUILD_ROOT/src" && mkdir -p "$BUILD_ROOT/src"
git archive HEAD | tar -x -C "$BUILD_ROOT/src"
chroot "$BUILD_ROOT" /bin/bash -c "cd /src && scripts/setup.sh > /setup.log 2>&1 || { tail -20 /setup.log; exit 1; }
  cmake -S . -B /build -G Ninja -DCMAKE_BUILD_TYPE=Release -DVLMHRL_NATIVE=OFF \
    -DVLMHRL_MARCH=x86-64-v3 > /configure.log &&
  cmake --build /build -j$JOBS --target vlmhrl-server vlmhrl vlmhrl-agent > /build.log 2>&1 ||
    { tail -30 /build.log; exit 1; }
  rm -rf /out && mkdir -p /out/bin /out/share/vlmhrl &&
  cp /build/server/vlmhrl-server /build/client/vlmhrl /build/client/vlmhrl-agent /out/bin/ &&
  cp -r model/assets /out/share/vlmhrl/model-assets &&
  (cp -r skills/pretrained /out/share/vlmhrl/skills 2> /dev/null || mkdir -p /out/share/vlmhrl/skills)"
echo "build stage: ok"

say "runtime stage: the Dockerfile's runtime packages only, binaries copied in"
RUN_ROOT=$WORK/runtime
prepare_root "$RUN_ROOT"
# The package list is read from the Dockerfile itself, so this checks what the image installs.
PKGS=$(sed -n '/^FROM debian:12 AS runtime/,/^COPY/p' docker/Dockerfile |
  sed -n '/apt-get install/,/rm -rf/p' | tr -d '\\' | tr ' ' '\n' |
  grep -E '^[a-z0-9][a-z0-9.+-]+$' | grep -vE '^(apt-get|install|rm|useradd)$' | sort -u | xargs)
echo "runtime packages: $PKGS"
chroot "$RUN_ROOT" /bin/bash -c "apt-get update -qq && DEBIAN_FRONTEND=noninteractive \
  apt-get install -y -qq --no-install-recommends $PKGS > /install.log 2>&1 ||
  { tail -20 /install.log; exit 1; }
  id vlmhrl > /dev/null 2>&1 || useradd --system --create-home --home-dir /var/lib/vlmhrl --uid 10001 vlmhrl"
cp -r "$BUILD_ROOT/out/bin/." "$RUN_ROOT/usr/local/bin/"
mkdir -p "$RUN_ROOT/usr/local/share/vlmhrl"
cp -r "$BUILD_ROOT/out/share/vlmhrl/." "$RUN_ROOT/usr/local/share/vlmhrl/"
missing=$(chroot "$RUN_ROOT" /bin/bash -c \
  'for b in /usr/local/bin/vlmhrl*; do ldd "$b" | grep "not found" || true; done')
[ -z "$missing" ] || { echo "runtime stage: unresolved libraries:"; echo "$missing"; exit 1; }
echo "runtime stage: every shared library resolves"

say "entrypoint as uid 10001: --print-config, serve, health check, SIGTERM"
# The ENTRYPOINT's arguments, with the listen address moved to a free loopback port.
ARGS=$(sed -n '/^ENTRYPOINT/,/]$/p' docker/Dockerfile | tr -d '\\\n' |
  sed -e 's/^ENTRYPOINT *\[//' -e 's/\] *$//' -e 's/", *"/ /g' -e 's/"//g')
ARGS=${ARGS/0.0.0.0:50051/127.0.0.1:50091}
ARGS=${ARGS/0.0.0.0:9464/127.0.0.1:9491}
echo "entrypoint: $ARGS"
chroot --userspec=10001:10001 "$RUN_ROOT" /bin/bash -c "cd /var/lib/vlmhrl && HOME=/var/lib/vlmhrl
  $ARGS --print-config > /var/lib/vlmhrl/config.txt || exit 1
  $ARGS --log-level warn > /var/lib/vlmhrl/server.log 2>&1 &
  pid=\$!
  for i in \$(seq 1 100); do
    vlmhrl --server 127.0.0.1:50091 health > /dev/null 2>&1 && break
    sleep 0.3
  done
  vlmhrl --server 127.0.0.1:50091 health || { cat /var/lib/vlmhrl/server.log; exit 1; }
  kill -TERM \$pid
  wait \$pid
  echo \"server exit status after SIGTERM: \$?\""
echo "verify: all checks passed (Docker itself was not run)"
