// The MPI side of base/communicator.h, built only with VLMHRL_MPI (mpi_communicator.cc);
// no_mpi.cc stands in without it.
#pragma once

#include <memory>

#include "vlmhrl/base/process_group.h"

namespace vlmhrl::base::detail {

// Initialises MPI once (MPI_THREAD_FUNNELED: only the main thread calls MPI) and returns
// MPI_COMM_WORLD; MPI is finalised at exit.
std::shared_ptr<Communicator> mpi_world(int* argc, char*** argv);

}  // namespace vlmhrl::base::detail
