// `vlmhrl-train sweep MATRIX.json`: runs the matrix's cells as resumable child processes, at
// most `jobs` at a time, in the matrix's order. Each cell trains in its state folder (out/,
// where the trainers checkpoint and resume) and its results folder (committed) gets eval.csv,
// copied as it grows, and config.json: the exact command, the source revision, the settings,
// the skills' checksums, the host's CPU model and the cell's status. A cell whose config.json
// says done is skipped; one whose state was lost restarts from frame 0 with the command its
// config.json holds, and says so there and in the log.
#pragma once

#include <filesystem>
#include <string>

namespace vlmhrl::agent {

struct SweepOptions {
  std::filesystem::path matrix_file;
  std::filesystem::path bin_dir;  // empty: this executable's folder
  int jobs = 0;                   // 0: one per core
  int nice = 10;
  std::string only;  // run only cells whose key contains this
  std::string cell;  // run only the cell with exactly this key (a Slurm array task's)
  double poll_seconds = 30.0;
  bool dry_run = false;  // print the commands and each cell's state, start nothing
  // Instead of running: write a Slurm batch script with one array task per cell not yet done,
  // each running this sweep with --cell (the same resume rules, one core each).
  std::filesystem::path slurm_script;
  std::string slurm_time = "24:00:00";  // each task's time limit
  // Each HRL cell on this many MPI processes (`mpiexec -np P [--hostfile F] vlmhrl-train hrl
  // ...`, docs/scale-out.md); baseline cells run on one. In a Slurm script each task asks for
  // P tasks and its mpiexec starts them inside the allocation.
  int mpi_processes = 1;
  std::filesystem::path mpi_hostfile;  // nodes for mpiexec (empty: this node, or Slurm's)
  std::string mpiexec = "mpirun";
};

int run_sweep(const SweepOptions& options);

}  // namespace vlmhrl::agent
