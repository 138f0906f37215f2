#include "vlmhrl/base/process_group.h"

#include <algorithm>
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

long number_in(const char* variable) {
  const char* n = std::getenv(variable);
  return n ? std::strtol(n, nullptr, 10) : 0;
}

// Whether the launcher started more than one process: its size says so, or this process's
// rank is not 0 (PMIx states only the rank).
bool several_processes() {
  return std::max(number_in("OMPI_COMM_WORLD_SIZE"), number_in("PMI_SIZE")) > 1 ||
         std::max({number_in("OMPI_COMM_WORLD_RANK"), number_in("PMI_RANK"),
                   number_in("PMIX_RANK")}) > 0;
}

}  // namespace

std::shared_ptr<Communicator> process_group(int* argc, char*** argv) {
  if (mpi_built() && started_by_mpi_launcher()) return detail::mpi_world(argc, argv);
  // Several copies of a binary without MPI would each train the whole run into the same files.
  if (!mpi_built() && started_by_mpi_launcher() && several_processes()) {
    std::fprintf(
        stderr,
        "%s: started as one of several processes, but built without MPI "
        "(VLMHRL_MPI=OFF): install libopenmpi-dev and rebuild, or run it as one "
        "process\n",
        argv != nullptr && *argv != nullptr && (*argv)[0] != nullptr ? (*argv)[0] : "vlmhrl");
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
