#include "vlmhrl/base/communicator.h"

#include <cstdlib>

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

}  // namespace vlmhrl::base
