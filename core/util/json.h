#pragma once
// Reading JSON whose errors name the file, the field and what was expected (core/util/error.h's
// one-line form "FILE: FIELD: MESSAGE"). Every reader of JSON in core/ (dataset files, camera
// paths, encoding and MLP configs, snapshots' configs) validates through JsonField, so the checks
// and their wording are written once.
#include <cstdint>
#include <initializer_list>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

namespace pleno {

struct JsonFile {
  std::string path;
  nlohmann::json doc;  // a JSON object (checked by read_json)
};

// Parses a file whose top level must be an object.
JsonFile read_json(const std::string& path);

// A value inside a document and where it is: `file` (a path, or a config's name such as
// "hash_grid") and `field`, the path inside it ("keyframes[3].position"; empty at the top).
// Children extend the path: member "key" of field f is "f.key" ("key" at the top), element i is
// "f[i]". The reads check type and range and throw pleno::Error naming file, field and what was
// expected, with the offending value where there is one ("expected a number, got \"abc\"").
class JsonField {
 public:
  JsonField(const nlohmann::json& value, std::string file, std::string field = "");
  explicit JsonField(const JsonFile& f) : JsonField(f.doc, f.path) {}

  const nlohmann::json& value() const { return *m_value; }
  const std::string& file() const { return m_file; }
  const std::string& field() const { return m_field; }
  [[noreturn]] void fail(const std::string& message) const;

  // The field path of member `key`.
  std::string path_of(const std::string& key) const;
  // Member `key` is present and not null (null is how JSON writers spell "not set").
  bool has(const char* key) const;
  // Member `key`; absent: "FIELD.key: missing" (followed by "; <expected>" when given).
  JsonField member(const char* key, const std::string& expected = "") const;
  // Member `key`, or nullopt when absent or null.
  std::optional<JsonField> find(const char* key) const;
  // Element i of an array (the caller has checked the size).
  JsonField element(size_t i) const;

  // Values. number: finite. integer: whole (16.0 counts), in [lo, hi]. boolean: true or false.
  // flag: true/false or a number (0 = false), as other tools' files write it. string: a string.
  double number() const;
  double number(double lo, double hi) const;
  int64_t integer(int64_t lo, int64_t hi) const;
  bool boolean() const;
  bool flag() const;
  std::string string() const;
  // An array of exactly n finite numbers ("expected an array of n numbers, got ...").
  std::vector<double> numbers(size_t n) const;
  // The value when it is an object / an array, else "expected <what>".
  const nlohmann::json& object(const std::string& what) const;
  const nlohmann::json& array(const std::string& what) const;
  // Refuses the first member not in `known` (and not `except`): "FIELD.key: <word>; expected one
  // of: a, b, c". Catches typos ("levels" for "n_levels") instead of silently using a default.
  void reject_unknown(std::initializer_list<const char*> known, const char* except = "type",
                      const std::string& word = "unknown field") const;

 private:
  const nlohmann::json* m_value;
  std::string m_file, m_field;
};

}  // namespace pleno
