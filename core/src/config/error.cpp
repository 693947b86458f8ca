// Locations in run files and the error that names them.
#include <frmdem/config/error.hpp>

#include <fmt/format.h>

namespace frmdem::config {

std::string Location::str() const {
  const std::string f = file.empty() ? "<config>" : file;
  // Without a position (e.g. a file that cannot be opened) only the file is named.
  if (line <= 0) return f;
  return fmt::format("{}:{}:{}", f, line, column);
}

ConfigError::~ConfigError() = default;

ConfigError::ConfigError(const Location& where, const std::string& message)
    : std::runtime_error(where.str() + ": " + message), where_(where), message_(message) {}

}  // namespace frmdem::config
