// SHA-256 of a file's bytes, as lowercase hex: the identity of weights and skills in run
// records and of a served checkpoint across server restarts.
#pragma once

#include <filesystem>
#include <string>

namespace vlmhrl::agent {

// Throws std::runtime_error naming the file when it cannot be read.
std::string sha256_file(const std::filesystem::path& path);

}  // namespace vlmhrl::agent
