// What a server checks and leaves behind at start, before and after it binds: that its data
// folders are writable by the user it runs as (a bind-mounted folder owned by another uid is
// the usual container mistake), and an address file naming where a local client reaches it.
#pragma once

#include <filesystem>
#include <string>

namespace vlmhrl::server {

// Creates `dir` if missing and writes (then removes) a probe file in it. Throws
// std::runtime_error naming the folder, `what` it is for, its owner and mode, and the uid
// this process runs as, with the remedy.
void check_writable_dir(const std::filesystem::path& dir, const std::string& what);

// The address a client on this machine dials for a server listening on `listen` and bound
// to `port`: the wildcard hosts (0.0.0.0, [::], empty) become the loopback address.
std::string local_address(const std::string& listen, int port);

// Writes local_address(listen, port) and a newline to `path`, atomically.
void write_address_file(const std::filesystem::path& path, const std::string& listen, int port);

}  // namespace vlmhrl::server
