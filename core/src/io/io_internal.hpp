// Helpers shared by the io/ room (not part of the public API).
#pragma once
#include <filesystem>
#include <string>
#include <string_view>

namespace frmdem::io::detail {

// Renames a finished temporary file over its destination; on failure removes
// the temporary and throws FileError naming path.
void commit_temp(const std::filesystem::path& tmp, const std::filesystem::path& path);

// The system's text for the current errno.
std::string errno_text();

// Without leading and trailing blanks (space, tab, CR, LF).
std::string_view trim(std::string_view s);

}  // namespace frmdem::io::detail
