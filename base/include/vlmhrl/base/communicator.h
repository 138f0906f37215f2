// The processes of one data-parallel training run (docs/scale-out.md). Every collective must be
// called by every rank, in the same order; a single process is a communicator of size 1 whose
// collectives return at once. The trainers take one of these and know nothing of MPI.
#pragma once

#include <cstdint>
#include <cstring>
#include <memory>
#include <span>
#include <string>
#include <vector>

namespace vlmhrl::base {

class Communicator {
 public:
  virtual ~Communicator() = default;
  virtual int rank() const = 0;
  virtual int size() const = 0;
  bool is_root() const { return rank() == 0; }
  // In place: every rank ends with the element-wise sum over the ranks, added in rank order
  // (0 + 1 + ... + P-1), so every rank holds the same bits and a rerun gives the same sums.
  virtual void sum(std::span<float> values) = 0;
  virtual void sum(std::span<double> values) = 0;
  // Every rank's bytes, indexed by rank.
  virtual std::vector<std::vector<uint8_t>> all_gather(std::span<const uint8_t> mine) = 0;
  // Ends every rank of the run (MPI_Abort): a rank that fails alone would leave the others
  // waiting in a collective. A single process exits with `code`.
  [[noreturn]] virtual void abort(int code) = 0;
  // "1 process", "2 MPI processes (Open MPI v4.1.4)".
  virtual std::string describe() const = 0;
};

// A communicator of one process (process_group.h gives MPI's world under mpirun).
std::shared_ptr<Communicator> single_process();

// Throws std::runtime_error on every rank when some rank's `value` (a checksum of its training
// state) differs from rank 0's; `what` names the state and the moment ("hrl trainer: the
// training state at iteration 12"). A collective.
void require_same_everywhere(Communicator& comm, uint64_t value, const std::string& what);

// Every rank's values of trivially copyable T, concatenated in rank order.
template <class T>
std::vector<T> all_gather_values(Communicator& comm, std::span<const T> mine) {
  const auto* bytes = reinterpret_cast<const uint8_t*>(mine.data());
  const auto parts = comm.all_gather(std::span<const uint8_t>(bytes, mine.size_bytes()));
  std::vector<T> out;
  for (const auto& p : parts) {
    const size_t n = p.size() / sizeof(T);
    const size_t at = out.size();
    out.resize(at + n);
    if (n > 0) std::memcpy(out.data() + at, p.data(), n * sizeof(T));
  }
  return out;
}

}  // namespace vlmhrl::base
