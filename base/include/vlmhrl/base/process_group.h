// The process group a training program runs in (library vlmhrl_process_group, linked only by
// the training programs, so that nothing else depends on MPI).
#pragma once

#include <memory>

#include "vlmhrl/base/communicator.h"

namespace vlmhrl::base {

// MPI's world when the binary was built with MPI (VLMHRL_MPI) and an MPI launcher started it
// (mpirun, srun: they set the environment this reads); else single_process(). The first such
// call initialises MPI, which is finalised at exit.
std::shared_ptr<Communicator> process_group(int* argc, char*** argv);

// Whether this binary was built with MPI.
bool mpi_built();

}  // namespace vlmhrl::base
