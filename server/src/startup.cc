#include "vlmhrl/server/startup.h"

#include <sys/stat.h>
#include <unistd.h>

#include <fstream>
#include <stdexcept>

#include "vlmhrl/base/atomic_file.h"

namespace vlmhrl::server {
namespace {

std::string owner_words(const std::filesystem::path& dir) {
  struct stat st {};
  if (::stat(dir.c_str(), &st) != 0) return "cannot be examined";
  char mode[8];
  std::snprintf(mode, sizeof mode, "%03o", static_cast<unsigned>(st.st_mode & 0777));
  return "is owned by uid " + std::to_string(st.st_uid) + " gid " + std::to_string(st.st_gid) +
         " with mode " + mode;
}

}  // namespace

void check_writable_dir(const std::filesystem::path& dir, const std::string& what) {
  const std::string remedy =
      "; this server runs as uid " + std::to_string(::getuid()) + " gid " +
      std::to_string(::getgid()) + ": give that uid write access (for a bind mount: chown -R " +
      std::to_string(::getuid()) + " on the host folder) or use a named volume";
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) {
    throw std::runtime_error(what + " " + dir.string() + ": cannot be created (" + ec.message() +
                             ")" + remedy);
  }
  const std::filesystem::path probe = dir / (".vlmhrl-write-probe." + std::to_string(::getpid()));
  {
    std::ofstream out(probe);
    out << "probe\n";
    if (out.good()) {
      out.close();
      std::filesystem::remove(probe, ec);
      return;
    }
  }
  throw std::runtime_error(what + " " + dir.string() + " is not writable: it " + owner_words(dir) +
                           remedy);
}

std::string local_address(const std::string& listen, int port) {
  if (listen.rfind("unix:", 0) == 0) return listen;
  const std::size_t colon = listen.rfind(':');
  std::string host = colon == std::string::npos ? "" : listen.substr(0, colon);
  if (host.empty() || host == "0.0.0.0" || host == "[::]" || host == "::") host = "127.0.0.1";
  return host + ":" + std::to_string(port);
}

void write_address_file(const std::filesystem::path& path, const std::string& listen, int port) {
  base::write_file_atomically(path, local_address(listen, port) + "\n");
}

}  // namespace vlmhrl::server
