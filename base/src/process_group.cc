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

}  // namespace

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

std::shared_ptr<Communicator> process_group(int* argc, char*** argv) {
  if (mpi_built() && started_by_mpi_launcher()) return detail::mpi_world(argc, argv);
  return single_process();
}

}  // namespace vlmhrl::base
