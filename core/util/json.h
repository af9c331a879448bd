#pragma once
// Reading a JSON file whose errors name the file (core/util/error.h's one-line form).
#include <nlohmann/json.hpp>
#include <string>

namespace pleno {

struct JsonFile {
  std::string path;
  nlohmann::json doc;  // a JSON object (checked by read_json)
};

// Parses a file whose top level must be an object.
JsonFile read_json(const std::string& path);

}  // namespace pleno
