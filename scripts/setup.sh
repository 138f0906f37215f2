#!/usr/bin/env bash
# Installs every Debian 12 package the project needs. Idempotent: installs only what is
# missing, and fails loudly when a package cannot be installed. Run as root.
set -euo pipefail

PACKAGES=(
  # toolchain
  build-essential cmake ninja-build ccache clang-format pkg-config git
  # wire contract and serving
  libgrpc++-dev libgrpc-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler
  prometheus-cpp-dev libssl-dev
  # numerics
  libeigen3-dev libopenblas-dev
  # images and video
  libopencv-core-dev libopencv-imgproc-dev libopencv-imgcodecs-dev libopencv-videoio-dev
  libgif-dev libpng-dev libjpeg62-turbo-dev
  # tests, CLI, logs, JSON, storage
  libgtest-dev libgmock-dev nlohmann-json3-dev libcli11-dev libspdlog-dev libsqlite3-dev sqlite3
  # data-parallel training across processes (optional at build time: VLMHRL_MPI)
  libopenmpi-dev openmpi-bin
  # the Python example robot (client/examples/parcel_robot.py) and its test
  python3-grpcio python3-protobuf
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#PACKAGES[@]} packages present"
  exit 0
fi

if [ "$(id -u)" -ne 0 ]; then
  echo "setup: missing packages: ${missing[*]}" >&2
  echo "setup: run as root (apt-get install needs it)" >&2
  exit 1
fi

echo "setup: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
if ! apt-get install -y -qq --no-install-recommends "${missing[@]}"; then
  echo "setup: apt-get install failed for: ${missing[*]}" >&2
  exit 1
fi
for p in "${missing[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" ||
    { echo "setup: package $p did not install" >&2; exit 1; }
done
echo "setup: done"
