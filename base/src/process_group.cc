#include "vlmhrl/base/process_group.h"

#include <cstdio>
#include <cstdlib>

#include "mpi_world.h"

namespace vlmhrl::base {

namespace {

// The variables Open MPI's, MPICH's and Slurm's PMI/PMIx launchers give every rank.
bool started_by_mpi_launcher() {
  for (const char* v : {"OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_RANK", "PMI_SIZE"})
    if (std::getenv(v) != nullptr) return true;
  return false;
}

// The launcher's process count, 0 when it does not say.
long launched_processes() {
  for (const char* v : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE"})
    if (const char* n = std::getenv(v)) return std::strtol(n, nullptr, 10);
  return 0;
}

}  // namespace

std::shared_ptr<Communicator> process_group(int* argc, char*** argv) {
  if (mpi_built() && started_by_mpi_launcher()) return detail::mpi_world(argc, argv);
  // Several copies of a binary without MPI would each train the whole run into the same files.
  if (!mpi_built() && started_by_mpi_launcher() && launched_processes() > 1) {
    std::fprintf(
        stderr,
        "%s: started as one of %ld processes, but built without MPI (VLMHRL_MPI=OFF): "
        "install libopenmpi-dev and rebuild, or run it without mpirun\n",
        argv != nullptr && *argv != nullptr && (*argv)[0] != nullptr ? (*argv)[0] : "vlmhrl",
        launched_processes());
    std::exit(2);
  }
  return single_process();
}

int fail(Communicator& comm, const std::string& program, const std::exception& error) {
  if (comm.size() == 1) {
    std::fprintf(stderr, "%s: %s\n", program.c_str(), error.what());
    return 1;
  }
  std::fprintf(stderr, "%s (process %d of %d): %s\n", program.c_str(), comm.rank(), comm.size(),
               error.what());
  comm.abort(1);
  return 1;  // abort() does not return
}

}  // namespace vlmhrl::base
