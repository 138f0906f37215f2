// Atomic file replacement: the content lands whole, failures throw naming the file and leave
// no temporary file, and a writer's own format-by-extension still works.
#include "vlmhrl/base/atomic_file.h"

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <stdexcept>

namespace vlmhrl::base {
namespace {

namespace fs = std::filesystem;

class AtomicFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("vlmhrl-atomic-" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) +
            "-" + ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string read(const fs::path& p) {
    std::ifstream f(p, std::ios::binary);
    std::stringstream s;
    s << f.rdbuf();
    return s.str();
  }
  std::size_t files() {
    return static_cast<std::size_t>(
        std::distance(fs::directory_iterator(dir_), fs::directory_iterator()));
  }
  fs::path dir_;
};

TEST_F(AtomicFileTest, ReplacesTheWholeContent) {
  const fs::path p = dir_ / "a.txt";
  write_file_atomically(p, "first version, longer than the second");
  write_file_atomically(p, std::string("two\0bytes", 9));
  EXPECT_EQ(read(p), std::string("two\0bytes", 9));
  EXPECT_EQ(files(), 1U);
}

TEST_F(AtomicFileTest, AFailedWriterLeavesTheOldFileAndNoTemporary) {
  const fs::path p = dir_ / "model.safetensors";
  write_file_atomically(p, "old");
  fs::path seen;
  EXPECT_THROW(replace_file_atomically(p,
                                       [&](const fs::path& tmp) {
                                         seen = tmp;
                                         std::ofstream(tmp) << "half";
                                         throw std::runtime_error("disk on fire");
                                       }),
               std::runtime_error);
  EXPECT_EQ(read(p), "old");
  EXPECT_EQ(files(), 1U);
  EXPECT_EQ(seen.parent_path(), dir_);
  EXPECT_EQ(seen.extension(), ".safetensors");  // writers may pick a format by extension
}

TEST_F(AtomicFileTest, ErrorsNameTheFile) {
  try {
    write_file_atomically(dir_ / "no-such-dir" / "x", "data");
    FAIL() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("no-such-dir"), std::string::npos) << e.what();
  }
  EXPECT_THROW(copy_file_atomically(dir_ / "missing", dir_ / "copy"), std::runtime_error);
  EXPECT_EQ(files(), 0U);
}

TEST_F(AtomicFileTest, CopiesOverAnExistingFile) {
  write_file_atomically(dir_ / "src", "new bytes");
  write_file_atomically(dir_ / "dst", "old bytes");
  copy_file_atomically(dir_ / "src", dir_ / "dst");
  EXPECT_EQ(read(dir_ / "dst"), "new bytes");
  EXPECT_EQ(files(), 2U);
}

}  // namespace
}  // namespace vlmhrl::base
