// The process group a training program runs in (library vlmhrl_process_group, linked only by
// the training programs, so that nothing else depends on MPI).
#pragma once

#include <exception>
#include <memory>
#include <string>

#include "vlmhrl/base/communicator.h"

namespace vlmhrl::base {

// MPI's world when the binary was built with MPI (VLMHRL_MPI) and an MPI launcher started it
// (mpirun, srun: they set the environment this reads); else single_process(). The first such
// call initialises MPI, which is finalised at exit.
std::shared_ptr<Communicator> process_group(int* argc, char*** argv);

// Whether this binary was built with MPI.
bool mpi_built();

// A training program's last word on an error: prints "program: what" (naming the process when
// there are several) and returns 1 for main to return; with several processes it ends them all
// instead (MPI_Abort), since the others may be waiting in a collective.
int fail(Communicator& comm, const std::string& program, const std::exception& error);

}  // namespace vlmhrl::base
