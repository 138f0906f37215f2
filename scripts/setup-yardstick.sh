#!/usr/bin/env bash
# Optional: installs the packages (PyTorch, NumPy, OpenBLAS, jemalloc) of the PyTorch CPU
# yardstick: the same workloads as ours (the skill ACModel, the Flamingo high-level policy)
# written in PyTorch, whose timings our speed figures are compared against. The yardstick
# script itself is kept outside this repository, in ../shared/bench/pytorch-yardstick next to
# the checkout, and is run by hand, e.g.
#   python3 ../shared/bench/pytorch-yardstick/torch_ref.py --only Skill --threads 1
# Benchmarks only; the build and tests never need it.
set -euo pipefail
PACKAGES=(python3-torch python3-numpy libopenblas0-openmp libjemalloc2)
missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && { echo "setup-yardstick: all present"; exit 0; }
[ "$(id -u)" -eq 0 ] || { echo "setup-yardstick: run as root to install ${missing[*]}" >&2; exit 1; }
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${missing[@]}"
echo "setup-yardstick: done"
