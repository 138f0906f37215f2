#!/usr/bin/env bash
# The container checked in a real engine: podman from Debian, run as root on a machine like
# the development one. It installs what it needs, writes the two host settings podman needs
# there (only when missing, and says so), makes a Debian 12 base image with debootstrap,
# builds docker/Dockerfile's server and agent images, and then, from the host's CLI:
#   health SERVING (the engine's own health check and the CLI), a first proposal, a short
#   training job, the container re-created on the same volume with the published policy
#   reloaded, simulated robots from the agent image playing against it, and a stop with
#   exit code 0.
# Prints each step's time and the image sizes; exits non-zero at the first failure.
#   docker/verify-podman.sh [WORK_DIR]     (default /tmp/vlmhrl-podman; about 2 GiB)
# Environment: VLMHRL_CLI (the host CLI, default build/client/vlmhrl, built when missing),
# PORT (host port, default 50561),
# MAX_IMAGE_MB (the server image's size limit, default 350), KEEP=1 keeps the containers,
# REUSE_IMAGES=1 skips the builds when both images exist (to rerun the checks alone).
# The images build from the committed tree (git archive HEAD), not from uncommitted edits.
set -euo pipefail
cd "$(dirname "$0")/.."
WORK=${1:-/tmp/vlmhrl-podman}
MIRROR=${MIRROR:-http://deb.debian.org/debian}
PORT=${PORT:-50561}
MAX_IMAGE_MB=${MAX_IMAGE_MB:-350}
CLI_BIN=${VLMHRL_CLI:-build/client/vlmhrl}
NAME=vlmhrl-verify
VOLUME=vlmhrl-verify-data
IMAGE=localhost/vlmhrl:verify
AGENT_IMAGE=localhost/vlmhrl-agent:verify
[ "$(id -u)" -eq 0 ] || { echo "verify-podman: run as root" >&2; exit 1; }

START=$(date +%s)
STEP_START=$START
step() {
  local now
  now=$(date +%s)
  [ "$STEP_START" != "$START" ] && printf '   (%ds)\n' $((now - STEP_START))
  STEP_START=$now
  printf '\n== [%4ds] %s\n' $((now - START)) "$*"
}
fail() { echo "verify-podman: FAILED: $*" >&2; exit 1; }
cleanup() {
  if [ "${KEEP:-0}" != 1 ]; then
    podman rm -f -t 5 "$NAME" > /dev/null 2>&1 || true
    podman ps -a --format '{{.Names}}' 2> /dev/null | grep "^$NAME-agent" |
      xargs -r podman rm -f > /dev/null 2>&1 || true
  fi
}
trap cleanup EXIT
mkdir -p "$WORK"

step "1. packages: podman, runc, debootstrap (Debian)"
need=()
for p in podman runc debootstrap uidmap slirp4netns netavark aardvark-dns fuse-overlayfs iptables; do
  dpkg -s "$p" > /dev/null 2>&1 || need+=("$p")
done
if [ ${#need[@]} -gt 0 ]; then
  echo "installing: ${need[*]}"
  apt-get install -y -qq --no-install-recommends "${need[@]}" > "$WORK/apt.log" 2>&1 ||
    { tail -20 "$WORK/apt.log"; fail "apt-get install"; }
fi
podman --version

step "2. host settings (/etc/containers/containers.conf)"
# Root here lacks CAP_SYS_RESOURCE, so podman's default ulimits cannot be set, and crun
# refuses the hybrid cgroup layout: podman needs fixed ulimits and the runc runtime.
CONF=/etc/containers/containers.conf
mkdir -p /etc/containers
touch "$CONF"
if ! grep -q '^default_ulimits' "$CONF"; then
  echo "writing [containers] default_ulimits to $CONF (missing)"
  printf '\n[containers]\ndefault_ulimits = ["nofile=20000:20000","nproc=4096:4096"]\n' >> "$CONF"
else
  echo "default_ulimits already set in $CONF"
fi
if ! grep -q '^runtime *=' "$CONF"; then
  echo "writing [engine] runtime = \"runc\" to $CONF (missing)"
  printf '\n[engine]\nruntime = "runc"\n' >> "$CONF"
else
  echo "runtime already set in $CONF"
fi
podman info --format '{{.Host.OCIRuntime.Name}} {{.Host.CgroupsVersion}}'

step "3. base image debian:12 (debootstrap, podman import)"
if podman image exists docker.io/library/debian:12; then
  echo "debian:12 already present"
else
  ROOTFS=$WORK/rootfs
  if [ ! -x "$ROOTFS/usr/bin/apt-get" ]; then
    rm -rf "$ROOTFS"
    debootstrap --variant=minbase bookworm "$ROOTFS" "$MIRROR" > "$WORK/debootstrap.log" 2>&1 ||
      { tail -20 "$WORK/debootstrap.log"; fail "debootstrap"; }
  fi
  # The image keeps the host's apt sources (the mirror this machine reaches).
  cp /etc/apt/sources.list.d/*.sources "$ROOTFS/etc/apt/sources.list.d/" 2> /dev/null || true
  [ -f /etc/apt/sources.list ] && cp /etc/apt/sources.list "$ROOTFS/etc/apt/sources.list"
  rm -rf "$ROOTFS/var/cache/apt/archives/"*.deb
  tar -C "$ROOTFS" -c . | podman import --change 'CMD ["/bin/bash"]' - docker.io/library/debian:12
fi

step "4. podman build: the server image (docker/Dockerfile, default target)"
REV=$(git rev-parse HEAD 2> /dev/null || echo unknown)
CONTEXT=$WORK/context
rm -rf "$CONTEXT" && mkdir -p "$CONTEXT"
if [ "$REV" != unknown ]; then
  git archive HEAD | tar -x -C "$CONTEXT"
  echo "context: git archive of $REV"
else
  tar -c --exclude=./build --exclude=./out --exclude=./.git . | tar -x -C "$CONTEXT"
fi
build() {  # build TARGET TAG LOG
  if [ "${REUSE_IMAGES:-0}" = 1 ] && podman image exists "$2"; then
    echo "reusing $2 (REUSE_IMAGES=1)"
    return
  fi
  podman build --format docker --network host -f "$CONTEXT/docker/Dockerfile" --target "$1" -t "$2" \
    --build-arg VLMHRL_REVISION="$REV" --jobs 1 "$CONTEXT" > "$3" 2>&1 ||
    { tail -30 "$3"; fail "podman build --target $1 (log: $3)"; }
}
build server "$IMAGE" "$WORK/build-server.log"
size_mb() { podman image inspect --format '{{.Size}}' "$1" | awk '{printf "%d", $1 / 1000000}'; }
SERVER_MB=$(size_mb "$IMAGE")
echo "server image: $SERVER_MB MB (limit $MAX_IMAGE_MB MB)"
[ "$SERVER_MB" -le "$MAX_IMAGE_MB" ] || fail "the server image is $SERVER_MB MB"

step "5. podman build: the agent image (--target agent)"
build agent "$AGENT_IMAGE" "$WORK/build-agent.log"
echo "agent image: $(size_mb "$AGENT_IMAGE") MB"

step "6. host CLI"
if [ ! -x "$CLI_BIN" ]; then
  cmake --build build --target vlmhrl > "$WORK/cli-build.log" 2>&1 ||
    { tail -20 "$WORK/cli-build.log"; fail "building the host CLI"; }
fi
TOKEN_FILE=$WORK/admin_token
[ -s "$TOKEN_FILE" ] || head -c 24 /dev/urandom | base64 > "$TOKEN_FILE"
chmod 644 "$TOKEN_FILE"
CLI() { "$CLI_BIN" --server "127.0.0.1:$PORT" --token "$(cat "$TOKEN_FILE")" "$@"; }
echo "$CLI_BIN"

run_server() {
  podman rm -f -t 5 "$NAME" > /dev/null 2>&1 || true
  podman run -d --name "$NAME" -p "127.0.0.1:$PORT:50051" -v "$VOLUME:/var/lib/vlmhrl" \
    -v "$TOKEN_FILE:/run/secrets/admin_token:ro" -e VLMHRL_ADMIN_TOKEN_FILE=/run/secrets/admin_token \
    "$IMAGE" > /dev/null || fail "podman run"
}
wait_healthy() {  # the engine's own HEALTHCHECK, then the host CLI
  for _ in $(seq 1 60); do
    podman healthcheck run "$NAME" > /dev/null 2>&1 && break
    [ "$(podman inspect --format '{{.State.Running}}' "$NAME")" = true ] ||
      { podman logs "$NAME" | tail -20; fail "the container exited"; }
    sleep 1
  done
  podman healthcheck run "$NAME" > /dev/null 2>&1 || { podman logs "$NAME" | tail -20; fail "unhealthy"; }
  echo "engine health check: healthy ($(podman inspect --format '{{.State.Health.Status}}' "$NAME"))"
  CLI health | tee "$WORK/health.txt"
  grep -q SERVING "$WORK/health.txt" || fail "health is not SERVING"
}

step "7. run with a volume; health"
podman volume rm -f "$VOLUME" > /dev/null 2>&1 || true
podman volume create "$VOLUME" > /dev/null
run_server
wait_healthy
CLI info | head -3

step "8. a first proposal from the host CLI (propose --level)"
CLI propose --level DiscoverHiddenBallBlueBoxR2 --level-seed 1 --greedy | tee "$WORK/propose.txt"
grep -q '^subgoal ' "$WORK/propose.txt" || fail "no subgoal proposed"

step "9. a short training job from the host CLI (simulated episodes, oracle skills)"
CLI train --target high-level --level DiscoverHiddenBallBlueBoxR2 --frames 1500 \
  --episodes-per-iteration 8 --eval-interval-frames 750 --eval-episodes 10 --seed 3 \
  --label verify-podman | tee "$WORK/train.txt"
grep -q 'SUCCEEDED' "$WORK/train.txt" || fail "the job did not succeed"
CLI jobs
CLI info > "$WORK/info-before.txt"
served_version() { grep '^task DiscoverHiddenBallBlueBoxR2 ' "$1" | grep -o 'policy v[0-9]*'; }
BEFORE=$(served_version "$WORK/info-before.txt")
echo "served after the job: $BEFORE"
[ "$BEFORE" != "policy v1" ] || fail "the job published nothing"

step "10. re-create the container on the same volume: the published policy is reloaded"
run_server
wait_healthy
CLI info > "$WORK/info-after.txt"
AFTER=$(served_version "$WORK/info-after.txt")
echo "served after re-creating: $AFTER"
[ "$AFTER" = "$BEFORE" ] || fail "served $AFTER after re-creating, $BEFORE before"

step "11. simulated robots from the agent image (4 episodes, oracle skills)"
podman run --rm --name "$NAME-agent" --network host "$AGENT_IMAGE" --server "127.0.0.1:$PORT" \
  --level DiscoverHiddenBallBlueBoxR2 --episodes 4 --concurrency 2 --eval > "$WORK/agent.txt" 2>&1 ||
  { tail -20 "$WORK/agent.txt"; fail "vlmhrl-agent"; }
tail -3 "$WORK/agent.txt"

step "12. stop (SIGTERM): exit code 0"
podman stop -t 30 "$NAME" > /dev/null
CODE=$(podman inspect --format '{{.State.ExitCode}}' "$NAME")
echo "exit code $CODE"
[ "$CODE" = 0 ] || { podman logs "$NAME" | tail -20; fail "exit code $CODE"; }
podman logs "$NAME" 2>&1 | tail -2

step "done"
echo "verify-podman: all checks passed; server image $SERVER_MB MB, agent image $(size_mb "$AGENT_IMAGE") MB, $(($(date +%s) - START)) s"
