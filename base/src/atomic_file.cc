#include "vlmhrl/base/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <stdexcept>
#include <string>

namespace vlmhrl::base {

namespace fs = std::filesystem;

namespace {

[[noreturn]] void fail(const std::string& what, const fs::path& p, int err) {
  throw std::runtime_error("cannot " + what + " " + p.string() + ": " + std::strerror(err));
}

fs::path temporary_for(const fs::path& path) {
  static std::atomic<unsigned long long> counter{0};
  const std::string unique = std::to_string(::getpid()) + "-" + std::to_string(counter++);
  // Appended piece by piece: GCC 12 warns falsely (-Wrestrict) on a chain of string +.
  std::string name = ".";
  name += path.stem().string();
  name += ".";
  name += unique;
  name += ".tmp";
  name += path.extension().string();
  return path.parent_path() / name;
}

void sync_file(const fs::path& p) {
  const int fd = ::open(p.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) fail("open", p, errno);
  const int rc = ::fsync(fd);
  const int err = errno;
  ::close(fd);
  if (rc != 0) fail("flush", p, err);
}

// A folder's fsync makes a rename in it durable; where a file system refuses it there is
// nothing more to do.
void sync_folder(const fs::path& folder) {
  const fs::path f = folder.empty() ? fs::path(".") : folder;
  const int fd = ::open(f.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return;
  ::fsync(fd);
  ::close(fd);
}

}  // namespace

PendingFile::PendingFile(fs::path target)
    : target_(std::move(target)), temp_(temporary_for(target_)) {}

PendingFile::~PendingFile() {
  if (committed_) return;
  std::error_code ec;
  fs::remove(temp_, ec);
}

void PendingFile::commit() {
  if (!fs::exists(temp_))
    throw std::runtime_error("cannot write " + target_.string() + ": nothing was written");
  sync_file(temp_);
  if (std::rename(temp_.c_str(), target_.c_str()) != 0)
    fail("rename " + temp_.string() + " to", target_, errno);
  committed_ = true;
  sync_folder(target_.parent_path());
}

void replace_file_atomically(const fs::path& path,
                             const std::function<void(const fs::path&)>& write) {
  PendingFile file(path);
  write(file.temp_path());
  file.commit();
}

void write_file_atomically(const fs::path& path, std::string_view data) {
  replace_file_atomically(path, [&](const fs::path& tmp) {
    const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd < 0) fail("create", tmp, errno);
    std::size_t done = 0;
    while (done < data.size()) {
      const ssize_t w = ::write(fd, data.data() + done, data.size() - done);
      if (w < 0 && errno == EINTR) continue;
      if (w <= 0) {
        const int err = w < 0 ? errno : EIO;
        ::close(fd);
        fail("write", tmp, err);
      }
      done += static_cast<std::size_t>(w);
    }
    if (::close(fd) != 0) fail("write", tmp, errno);
  });
}

void copy_file_atomically(const fs::path& from, const fs::path& to) {
  replace_file_atomically(to, [&](const fs::path& tmp) {
    std::error_code ec;
    fs::copy_file(from, tmp, fs::copy_options::overwrite_existing, ec);
    if (ec)
      throw std::runtime_error("cannot copy " + from.string() + " to " + to.string() + ": " +
                               ec.message());
  });
}

}  // namespace vlmhrl::base
