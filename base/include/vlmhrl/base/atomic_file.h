// Files replaced atomically: a reader (or a restart after a crash) sees the old file or the
// new one, never a part. The new content goes to a temporary file in the same folder, is
// flushed to disk, renamed over the target, and the folder is flushed so the rename lasts.
// Failures throw std::runtime_error naming the file and leave no temporary file behind.
#pragma once

#include <filesystem>
#include <functional>
#include <string_view>

namespace vlmhrl::base {

// A file being replaced: write temp_path() (named "<folder>/.<stem>.<unique>.tmp<extension>",
// so writers that choose a format by the extension still work), then commit(). Destroyed
// without a commit, it removes the temporary file and the target stays as it was.
class PendingFile {
 public:
  explicit PendingFile(std::filesystem::path target);
  ~PendingFile();
  PendingFile(const PendingFile&) = delete;
  PendingFile& operator=(const PendingFile&) = delete;

  const std::filesystem::path& temp_path() const { return temp_; }
  const std::filesystem::path& target() const { return target_; }
  void commit();

 private:
  std::filesystem::path target_, temp_;
  bool committed_ = false;
};

void write_file_atomically(const std::filesystem::path& path, std::string_view data);

// `write` fills the temporary file it is given; then it replaces `path`.
void replace_file_atomically(const std::filesystem::path& path,
                             const std::function<void(const std::filesystem::path&)>& write);

// Copies `from` over `to` atomically.
void copy_file_atomically(const std::filesystem::path& from, const std::filesystem::path& to);

}  // namespace vlmhrl::base
