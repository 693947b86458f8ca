// Helpers shared by the io_*.cpp files (not part of the public API).
#pragma once
#include <filesystem>
#include <string>

namespace frmdem::io::detail {

// Renames a finished temporary file over its destination; on failure removes
// the temporary and throws FileError naming path.
void commit_temp(const std::filesystem::path& tmp, const std::filesystem::path& path);

// The system's text for the current errno.
std::string errno_text();

}  // namespace frmdem::io::detail
