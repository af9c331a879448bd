#include "core/util/error.h"

namespace pleno {

std::string error_text(const std::string& file, const std::string& field, const std::string& message) {
  std::string s;
  if (!file.empty()) s += file + ": ";
  if (!field.empty()) s += field + ": ";
  s += message;
  return s;
}

void throw_error(const std::string& file, const std::string& field, const std::string& message) {
  throw Error(error_text(file, field, message));
}

}  // namespace pleno
