#!/usr/bin/env bash
# vlmhrl-train sweep on a one-cell matrix (a tiny HRL run with oracle skills): the run finishes
# and is published (eval.csv, config.json with the command, revision, CPU and status done); a
# second sweep skips the finished cells; a cell whose state was lost restarts from frame 0 with
# its committed command, says so, and keeps the earlier curve; a baseline cell's carried state
# (committed with its results) is restored on a machine without it.
#   sweep_test.sh VLMHRL_TRAIN
set -euo pipefail
train=$1
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cat >"$work/matrix.json" <<JSON
{
  "state_dir": "$work/out", "results_dir": "$work/results",
  "eval_interval": 100, "eval_episodes": 2,
  "configs": {"tiny": {"trainer": "hrl", "args": ["--skills", "oracle", "--episodes", "2",
                                                  "--minibatch", "2", "--epochs", "1"]},
              "base": {"trainer": "baseline", "carry_state": ["state.safetensors"]}},
  "runs": [{"config": "tiny", "levels": ["DiscoverHiddenBallBlueBoxR2"], "seeds": [1],
            "frames": 150},
           {"config": "base", "levels": ["DiscoverHiddenBallBlueBoxR2"], "seeds": [1],
            "frames": 640}]
}
JSON
cell=DiscoverHiddenBallBlueBoxR2/tiny/s1
fail() { echo "FAIL: $*"; exit 1; }

"$train" sweep "$work/matrix.json" --poll-seconds 1 >"$work/log1" 2>&1 || fail "first sweep: $(cat "$work/log1")"
res="$work/results/$cell"
[ -f "$res/eval.csv" ] || fail "no eval.csv published"
head -1 "$res/eval.csv" | grep -q '^frames,return_mean,return_std,success_rate' || fail "eval.csv header"
[ "$(sed -n 2p "$res/eval.csv" | cut -d, -f1)" = 0 ] || fail "no frame-0 row"
grep -q '"status": "done"' "$res/config.json" || fail "status not done: $(cat "$res/config.json")"
grep -q '"command": "vlmhrl-train hrl' "$res/config.json" || fail "no command"
grep -q '"cpu_model"' "$res/config.json" || fail "no CPU model"
grep -q '"revision"' "$res/config.json" || fail "no revision"
grep -q '"checkout"' "$res/config.json" || fail "no checkout revision"

cp "$work/out/DiscoverHiddenBallBlueBoxR2/base/s1/state.safetensors" "$work/base-state.safetensors"

"$train" sweep "$work/matrix.json" >"$work/log2" 2>&1 || fail "second sweep"
grep -q "0 cells to run" "$work/log2" || fail "a done cell ran again: $(cat "$work/log2")"

# A new machine: the results are in git, the training state is not.
rm -rf "$work/out"
sed -i 's/"status": "done"/"status": "running"/' "$res/config.json"
"$train" sweep "$work/matrix.json" >"$work/log3" 2>&1 || fail "third sweep"
grep -q "training state is lost" "$work/log3" || fail "the restart was not said: $(cat "$work/log3")"
[ -f "$res/eval-lost-1.csv" ] || fail "the earlier curve was not kept"
grep -q '"restarts_from_zero": 1' "$res/config.json" || fail "restart not recorded"
grep -q '"status": "done"' "$res/config.json" || fail "the restarted run did not finish"
# The baseline cell, as if stopped with its state carried into the results and then moved to a
# new machine: the sweep restores the state, the run resumes at its budget and is done.
bres="$work/results/DiscoverHiddenBallBlueBoxR2/base/s1"
grep -q '"status": "done"' "$bres/config.json" || fail "baseline cell not done"
mkdir -p "$bres/state"
cp "$work/base-state.safetensors" "$bres/state/state.safetensors"
sed -i 's/"status": "done"/"status": "stopped"/' "$bres/config.json"
rm -rf "$work/out"
"$train" sweep "$work/matrix.json" --only base >"$work/log4" 2>&1 || fail "fourth sweep: $(cat "$work/log4")"
grep -q "restored its carried state" "$work/log4" || fail "not restored: $(cat "$work/log4")"
grep -q "training state is lost" "$work/log4" && fail "restarted instead of restored"
grep -q '"status": "done"' "$bres/config.json" || fail "the restored run is not done"
[ ! -d "$bres/state" ] || fail "a done run keeps its carried state"

# A Slurm array script: one task per cell not done, each the sweep on its own cell. Run here as
# Slurm would run task 0 (no Slurm on this machine): the cell resumes and finishes.
sed -i 's/"status": "done"/"status": "stopped"/' "$res/config.json"
rm -rf "$work/out/$cell"
"$train" sweep "$work/matrix.json" --slurm "$work/matrix.sbatch" --slurm-time 02:00:00 \
  >"$work/log5" 2>&1 || fail "--slurm: $(cat "$work/log5")"
grep -q "1 array tasks" "$work/log5" || fail "--slurm said: $(cat "$work/log5")"
for want in "#SBATCH --array=0-0" "#SBATCH --time=02:00:00" "#SBATCH --cpus-per-task=1" \
            "  $cell" '--cell "${cells[$SLURM_ARRAY_TASK_ID]}"'; do
  grep -qF -- "$want" "$work/matrix.sbatch" || fail "the script lacks '$want': $(cat "$work/matrix.sbatch")"
done
grep -qF "DiscoverHiddenBallBlueBoxR2/base/s1" "$work/matrix.sbatch" && fail "a done cell got a task"
SLURM_ARRAY_TASK_ID=0 bash "$work/matrix.sbatch" >"$work/log6" 2>&1 || fail "task 0: $(cat "$work/log6")"
grep -q '"status": "done"' "$res/config.json" || fail "task 0 did not finish its cell"
# HRL cells on MPI processes: the launcher prefixes the HRL cell's command (not the baseline's)
# and a Slurm task asks for that many tasks.
"$train" sweep "$work/matrix.json" --dry-run --mpi-processes 2 --mpi-hostfile "$work/hosts" \
  >"$work/log8" 2>&1 || fail "--mpi-processes dry run: $(cat "$work/log8")"
grep "^$cell " "$work/log8" | grep -qF "mpirun -np 2 --hostfile $work/hosts vlmhrl-train hrl" ||
  fail "no mpirun prefix: $(cat "$work/log8")"
grep "^DiscoverHiddenBallBlueBoxR2/base/s1 " "$work/log8" | grep -q mpirun &&
  fail "a baseline cell got mpirun: $(cat "$work/log8")"
sed -i 's/"status": "done"/"status": "stopped"/' "$res/config.json"
"$train" sweep "$work/matrix.json" --slurm "$work/mpi.sbatch" --mpi-processes 2 \
  >"$work/log9" 2>&1 || fail "--slurm with MPI: $(cat "$work/log9")"
grep -qF "#SBATCH --ntasks=2" "$work/mpi.sbatch" || fail "no --ntasks=2: $(cat "$work/mpi.sbatch")"
grep -qF -- "--mpi-processes 2 --mpiexec mpirun" "$work/mpi.sbatch" ||
  fail "the task's sweep lacks the MPI flags: $(cat "$work/mpi.sbatch")"
"$train" sweep "$work/matrix.json" --cell nope/x/s1 >"$work/log7" 2>&1 && fail "an unknown --cell ran"
grep -q "no such cell" "$work/log7" || fail "unknown --cell said: $(cat "$work/log7")"
echo "sweep_test: ok"
