#include "vlmhrl/base/communicator.h"

#include <cstdio>
#include <cstdlib>
#include <stdexcept>

namespace vlmhrl::base {

namespace {

class SingleProcess final : public Communicator {
 public:
  int rank() const override { return 0; }
  int size() const override { return 1; }
  void sum(std::span<float>) override {}
  void sum(std::span<double>) override {}
  std::vector<std::vector<uint8_t>> all_gather(std::span<const uint8_t> mine) override {
    return {std::vector<uint8_t>(mine.begin(), mine.end())};
  }
  [[noreturn]] void abort(int code) override { std::exit(code); }
  std::string describe() const override { return "1 process"; }
};

}  // namespace

std::shared_ptr<Communicator> single_process() {
  return std::make_shared<SingleProcess>();
}

void require_same_everywhere(Communicator& comm, uint64_t value, const std::string& what) {
  if (comm.size() == 1) return;
  const std::vector<uint64_t> all =
      all_gather_values<uint64_t>(comm, std::span<const uint64_t>(&value, 1));
  for (size_t r = 1; r < all.size(); ++r)
    if (all[r] != all[0]) {
      char buf[160];
      std::snprintf(
          buf, sizeof(buf), " of process %zu (checksum %016llx) differs from process 0's (%016llx)",
          r, static_cast<unsigned long long>(all[r]), static_cast<unsigned long long>(all[0]));
      throw std::runtime_error(what + buf + ": the processes diverged");
    }
}

}  // namespace vlmhrl::base
