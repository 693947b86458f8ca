// Where something is in a run file, and the error that names it. Every
// configuration error of frmdem and its plugins is a ConfigError.
#pragma once
#include <stdexcept>
#include <string>

namespace frmdem::config {

// Where something is in a YAML file (1-based line and column).
struct Location {
  std::string file;
  int line = 0;
  int column = 0;
  std::string str() const;  // "file:line:column"
};

// what() is "file:line:column: message".
class ConfigError : public std::runtime_error {
 public:
  ConfigError(const Location& where, const std::string& message);
  ConfigError(const ConfigError&) = default;
  // Out of line: the vtable and typeinfo live in libfrmdem, so an error thrown
  // by a plugin does not point into the plugin's library once it is unloaded.
  ~ConfigError() override;
  const Location& where() const { return where_; }
  const std::string& message() const { return message_; }

 private:
  Location where_;
  std::string message_;
};

}  // namespace frmdem::config
