#pragma once
// The project's error type. Thrown at I/O and configuration boundaries; the message names the
// file, the field and what was expected, so the CLI can print it as one line and the GUI can
// show it without knowing where it came from.
#include <stdexcept>
#include <string>

namespace pleno {

class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// "FILE: FIELD: MESSAGE" with empty parts left out.
std::string error_text(const std::string& file, const std::string& field, const std::string& message);

[[noreturn]] void throw_error(const std::string& file, const std::string& field, const std::string& message);

}  // namespace pleno
