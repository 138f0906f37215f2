// MPI_COMM_WORLD as a Communicator. Sums are not MPI_Allreduce: the MPI standard leaves its
// order of additions to the implementation (and, for some algorithms, to the rank), so the
// ranks could end with different bits. Here each rank adds its slice of the vector over the
// ranks in rank order (an all-to-all of slices), then every rank gathers every slice: the same
// traffic as a ring all-reduce, one fixed order, identical bits everywhere.
#include <mpi.h>

#include <algorithm>
#include <climits>
#include <cstdlib>
#include <stdexcept>
#include <string>

#include "mpi_world.h"

namespace vlmhrl::base {

bool mpi_built() {
  return true;
}

namespace detail {
namespace {

void check(int rc, const char* what) {
  if (rc == MPI_SUCCESS) return;
  char msg[MPI_MAX_ERROR_STRING];
  int len = 0;
  MPI_Error_string(rc, msg, &len);
  throw std::runtime_error(std::string(what) + ": " + std::string(msg, static_cast<size_t>(len)));
}

template <class T>
MPI_Datatype mpi_type();
template <>
MPI_Datatype mpi_type<float>() {
  return MPI_FLOAT;
}
template <>
MPI_Datatype mpi_type<double>() {
  return MPI_DOUBLE;
}

class MpiWorld final : public Communicator {
 public:
  MpiWorld() {
    check(MPI_Comm_rank(MPI_COMM_WORLD, &rank_), "MPI_Comm_rank");
    check(MPI_Comm_size(MPI_COMM_WORLD, &size_), "MPI_Comm_size");
    char lib[MPI_MAX_LIBRARY_VERSION_STRING];
    int len = 0;
    MPI_Get_library_version(lib, &len);
    library_.assign(lib, static_cast<size_t>(len));
    library_ = library_.substr(0, library_.find_first_of(",\n"));
  }
  int rank() const override { return rank_; }
  int size() const override { return size_; }
  void sum(std::span<float> v) override { ordered_sum(v, scratch_f_); }
  void sum(std::span<double> v) override { ordered_sum(v, scratch_d_); }

  std::vector<std::vector<uint8_t>> all_gather(std::span<const uint8_t> mine) override {
    if (mine.size() > static_cast<size_t>(INT_MAX))
      throw std::invalid_argument("all_gather: more than 2^31 bytes from one rank");
    const int n = static_cast<int>(mine.size());
    std::vector<int> counts(static_cast<size_t>(size_)), displs(static_cast<size_t>(size_));
    check(MPI_Allgather(&n, 1, MPI_INT, counts.data(), 1, MPI_INT, MPI_COMM_WORLD),
          "MPI_Allgather");
    int64_t total = 0;
    for (int r = 0; r < size_; ++r) {
      displs[static_cast<size_t>(r)] = static_cast<int>(total);
      total += counts[static_cast<size_t>(r)];
    }
    if (total > INT_MAX) throw std::invalid_argument("all_gather: more than 2^31 bytes in all");
    std::vector<uint8_t> all(static_cast<size_t>(std::max<int64_t>(total, 1)));
    check(MPI_Allgatherv(mine.data(), n, MPI_BYTE, all.data(), counts.data(), displs.data(),
                         MPI_BYTE, MPI_COMM_WORLD),
          "MPI_Allgatherv");
    std::vector<std::vector<uint8_t>> out(static_cast<size_t>(size_));
    for (int r = 0; r < size_; ++r) {
      const auto* b = all.data() + displs[static_cast<size_t>(r)];
      out[static_cast<size_t>(r)].assign(b, b + counts[static_cast<size_t>(r)]);
    }
    return out;
  }

  [[noreturn]] void abort(int code) override {
    MPI_Abort(MPI_COMM_WORLD, code);
    std::exit(code);
  }

  std::string describe() const override {
    return std::to_string(size_) + " MPI process" + (size_ == 1 ? "" : "es") + " (" + library_ +
           ")";
  }

 private:
  // Slices of at most 2^30 elements keep every count an int.
  template <class T>
  void ordered_sum(std::span<T> v, std::vector<T>& scratch) {
    if (size_ == 1) return;
    constexpr size_t kPiece = size_t{1} << 30;
    for (size_t at = 0; at < v.size(); at += kPiece)
      ordered_sum_piece(v.subspan(at, std::min(kPiece, v.size() - at)), scratch);
  }

  template <class T>
  void ordered_sum_piece(std::span<T> v, std::vector<T>& scratch) {
    const auto P = static_cast<size_t>(size_), me = static_cast<size_t>(rank_);
    const size_t n = v.size();
    std::vector<int> counts(P), displs(P), recv_counts(P), recv_displs(P);
    for (size_t r = 0; r < P; ++r) {
      const size_t b = n * r / P, e = n * (r + 1) / P;
      displs[r] = static_cast<int>(b);
      counts[r] = static_cast<int>(e - b);
    }
    const size_t mine = static_cast<size_t>(counts[me]);
    for (size_t q = 0; q < P; ++q) {
      recv_counts[q] = static_cast<int>(mine);
      recv_displs[q] = static_cast<int>(q * mine);
    }
    scratch.resize(std::max<size_t>(P * mine, 1));
    const MPI_Datatype t = mpi_type<T>();
    check(MPI_Alltoallv(v.data(), counts.data(), displs.data(), t, scratch.data(),
                        recv_counts.data(), recv_displs.data(), t, MPI_COMM_WORLD),
          "MPI_Alltoallv");
    T* out = v.data() + displs[me];
    for (size_t i = 0; i < mine; ++i) {
      T acc = scratch[i];
      for (size_t q = 1; q < P; ++q) acc += scratch[q * mine + i];
      out[i] = acc;
    }
    check(MPI_Allgatherv(MPI_IN_PLACE, 0, t, v.data(), counts.data(), displs.data(), t,
                         MPI_COMM_WORLD),
          "MPI_Allgatherv");
  }

  int rank_ = 0, size_ = 1;
  std::string library_;
  std::vector<float> scratch_f_;
  std::vector<double> scratch_d_;
};

void finalize_at_exit() {
  int finalized = 0;
  MPI_Finalized(&finalized);
  if (!finalized) MPI_Finalize();
}

}  // namespace

std::shared_ptr<Communicator> mpi_world(int* argc, char*** argv) {
  static std::shared_ptr<Communicator> world;
  if (world) return world;
  int initialized = 0;
  check(MPI_Initialized(&initialized), "MPI_Initialized");
  if (!initialized) {
    int provided = 0;
    check(MPI_Init_thread(argc, argv, MPI_THREAD_FUNNELED, &provided), "MPI_Init_thread");
    std::atexit(finalize_at_exit);
  }
  world = std::make_shared<MpiWorld>();
  return world;
}

}  // namespace detail
}  // namespace vlmhrl::base
