// Built without MPI: process_group() never calls mpi_world().
#include <stdexcept>

#include "mpi_world.h"

namespace vlmhrl::base {

bool mpi_built() {
  return false;
}

namespace detail {

std::shared_ptr<Communicator> mpi_world(int*, char***) {
  throw std::logic_error("this binary was built without MPI (VLMHRL_MPI=OFF)");
}

}  // namespace detail
}  // namespace vlmhrl::base
