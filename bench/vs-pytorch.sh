#!/usr/bin/env bash
# Our engine beside PyTorch on the same workloads, on this host, in one run: the PyTorch CPU
# yardstick (torch_ref.py, kept outside the repository in ../shared/bench/pytorch-yardstick;
# its packages come from scripts/setup-yardstick.sh) and our benchmarks (vlmhrl-bench-hrl
# --yardstick, vlmhrl-bench-skill), alternated ROUNDS times, one thread each, at the
# yardstick's `small` configuration (16 latents, resampler depth 1, 84 subgoals). Prints the
# CPU model and one table: each side's median over the rounds, and ours / PyTorch as a speed
# ratio (above 1: we are faster).
#   bench/vs-pytorch.sh [ROUNDS]          (default 2; about 4 minutes per round)
# Environment: BUILD (default build), YARDSTICK (the yardstick's folder), BUDGET (seconds of
# timing per PyTorch workload, default 3), MIN_TIME (ours, default 2), TORCH_ISA (default
# native; avx2 holds PyTorch to AVX2 on an AVX-512 host, see below). Quiet the machine first:
# other processes on the same cores make both sides slower, not equally.
#
# TORCH_ISA=avx2 stands in for an AVX2-only host: run it with BUILD pointing at a
# -DVLMHRL_NATIVE=OFF build (our AVX2 kernels). PyTorch then runs the yardstick's `haswell`
# variant (OpenBLAS's AVX2 kernels), oneDNN's convolutions are held to AVX2
# (ONEDNN_MAX_CPU_ISA), and glibc malloc keeps freed memory (GLIBC_TUNABLES) in place of the
# jemalloc preload, which that variant drops: measured within 5% of jemalloc on the PPO rows.
set -euo pipefail
cd "$(dirname "$0")/.."
ROUNDS=${1:-2}
BUILD=${BUILD:-build}
YARDSTICK=${YARDSTICK:-../shared/bench/pytorch-yardstick}
BUDGET=${BUDGET:-3}
MIN_TIME=${MIN_TIME:-2}
TORCH_ISA=${TORCH_ISA:-native}
case "$TORCH_ISA" in
  native) variant=jemalloc; torch_env=() ;;
  avx2)
    variant=haswell
    torch_env=(ONEDNN_MAX_CPU_ISA=AVX2
      GLIBC_TUNABLES=glibc.malloc.mmap_threshold=33554432:glibc.malloc.trim_threshold=4294967296:glibc.malloc.top_pad=268435456)
    ;;
  *) echo "vs-pytorch: TORCH_ISA is native or avx2, not $TORCH_ISA" >&2; exit 1 ;;
esac
for b in "$BUILD/bench/vlmhrl-bench-hrl" "$BUILD/bench/vlmhrl-bench-skill"; do
  [ -x "$b" ] || { echo "vs-pytorch: $b is missing (make build)" >&2; exit 1; }
done
[ -f "$YARDSTICK/torch_ref.py" ] || { echo "vs-pytorch: no $YARDSTICK/torch_ref.py" >&2; exit 1; }
/usr/bin/python3 -c 'import torch' 2> /dev/null ||
  { echo "vs-pytorch: PyTorch is missing (scripts/setup-yardstick.sh)" >&2; exit 1; }
# The yardstick writes next to itself: run a copy.
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mkdir -p "$work/yardstick" && cp -r "$YARDSTICK"/. "$work/yardstick/"

CPU=$(lscpu | sed -n 's/^Model name: *//p' | head -1)
ISA=$(grep -qw avx512f /proc/cpuinfo && echo "AVX-512" || (grep -qw avx2 /proc/cpuinfo && echo "AVX2" || echo "no AVX2"))
echo "host: $CPU ($ISA), $(nproc) cores; load before: $(cut -d' ' -f1-3 /proc/loadavg)"
echo "PyTorch: variant $variant ${torch_env[*]}; ours: $BUILD"
for r in $(seq 1 "$ROUNDS"); do
  echo "round $r/$ROUNDS: PyTorch" >&2
  env "${torch_env[@]}" /usr/bin/python3 "$work/yardstick/torch_ref.py" --threads 1 \
    --variants "$variant" --lm small \
    --latents 16 --perceiver-depth 1 --subgoals 84 --max-wait 0 --budget "$BUDGET" \
    > "$work/torch-$r.txt" 2> "$work/torch-$r.err" ||
    { tail -20 "$work/torch-$r.err"; exit 1; }
  cp "$work/yardstick/torch_ref.json" "$work/torch-$r.json"  # the rows, written by the yardstick
  echo "round $r/$ROUNDS: ours" >&2
  "$BUILD/bench/vlmhrl-bench-hrl" --yardstick --dense-adam --configs small --threads 1 \
    --min-time "$MIN_TIME" > "$work/hrl-$r.txt"
  "$BUILD/bench/vlmhrl-bench-skill" --threads 1 --min-time "$MIN_TIME" > "$work/skill-$r.txt"
done

/usr/bin/python3 - "$work" "$ROUNDS" << 'PY'
import json, re, statistics, sys
work, rounds = sys.argv[1], int(sys.argv[2])
torch, ours = {}, {}
for r in range(1, rounds + 1):
    for run in json.load(open(f"{work}/torch-{r}.json"))["runs"]:
        for row in run["rows"]:
            torch.setdefault(row["name"], []).append(row["median_s"] * 1e3)
    for line in open(f"{work}/hrl-{r}.txt"):
        m = re.match(r"\s+small\s+(.+?)\s+median\s+([\d.]+) ms", line)
        if m:
            ours.setdefault(m.group(1), []).append(float(m.group(2)))
    for line in open(f"{work}/skill-{r}.txt"):
        # workload, frames/s, frames/cpu-s, wall ms, cpu ms, GFLOP/s, runs
        m = re.match(r"(.+?)\s+[\d.]+\s+[\d.]+\s+([\d.]+)\s+[\d.]+\s+[\d.]+\s+\d+\s*$", line)
        if m:
            ours.setdefault(m.group(1).strip(), []).append(float(m.group(2)))
med = lambda v: statistics.median(v) if v else None
def find(d, pattern):
    keys = [k for k in d if re.search(pattern, k)]
    return (keys[0], med(d[keys[0]])) if keys else (None, None)
rows = []
def add(label, torch_pattern, ours_pattern, ours_ms=None, note=""):
    tk, t = find(torch, torch_pattern)
    ok, o = find(ours, ours_pattern) if ours_ms is None else ("derived", ours_ms)
    rows.append((label, t, o, note))
for hist in ("abstract", "full"):
    add(f"HL infer small {hist} (full recompute)", rf"^HL infer small {hist}$",
        rf"^HL infer {hist}, full recompute")
for hist in ("abstract", "full"):
    add(f"HL PPO small {hist}, M=8", rf"^HL PPO TuneAll small {hist}$",
        rf"^HL PPO TuneAll {hist}, M=8, dense Adam")
add("skill step, B=16", r"^Skill step$", r"^skill inference \(SkillRunner::act\), batch 16$")
# Our skill benchmark times a whole PPO update (16x40 frames collected, 4 epochs of one
# 640-frame minibatch) and the collection alone: a minibatch is (update - collection) / 4.
_, upd = find(ours, r"^PPO update \(Table 2\)")
_, col = find(ours, r"^PPO collection alone")
derived = (upd - col) / 4 if upd and col else None
add("skill PPO update, 640 frames (one minibatch)", r"^Skill PPO update$", None, derived,
    "ours: (PPO update - its collection) / 4")
print()
print("| workload | PyTorch ms | ours ms | speed ratio (PyTorch / ours) |")
print("|---|---|---|---|")
for label, t, o, note in rows:
    ratio = f"{t / o:.2f}" if t and o else "-"
    fmt = lambda v: f"{v:.2f}" if v is not None else "-"
    print(f"| {label} | {fmt(t)} | {fmt(o)} | {ratio} |" + (f" {note}" if note else ""))
for hist in ("abstract", "full"):
    _, t = find(torch, rf"^HL infer small {hist}$")
    _, o = find(ours, rf"^HL propose {hist}, incremental")
    if t and o:
        print(f"| HL propose {hist}: ours incremental vs PyTorch's recompute | {t:.2f} | {o:.2f} | {t / o:.1f} |")
print(f"\n(medians over {rounds} alternating rounds; one thread each)")
PY
