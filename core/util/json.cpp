#include "core/util/json.h"

#include "core/util/error.h"
#include "core/util/file_util.h"

namespace pleno {

using json = nlohmann::json;

JsonFile read_json(const std::string& path) {
  JsonFile f{path, {}};
  const std::string text = read_file_text(path);
  try {
    f.doc = json::parse(text);
  } catch (const json::exception& e) {  // parse_error, or out_of_range for numbers like 1e999
    throw_error(path, "", std::string("invalid JSON: ") + e.what());
  }
  if (!f.doc.is_object()) throw_error(path, "", "expected a JSON object at the top level");
  return f;
}

}  // namespace pleno
