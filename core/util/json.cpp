#include "core/util/json.h"

#include <cmath>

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

JsonField::JsonField(const json& value, std::string file, std::string field)
    : m_value(&value), m_file(std::move(file)), m_field(std::move(field)) {}

void JsonField::fail(const std::string& message) const { throw_error(m_file, m_field, message); }

std::string JsonField::path_of(const std::string& key) const { return m_field.empty() ? key : m_field + "." + key; }

bool JsonField::has(const char* key) const {
  if (!m_value->is_object()) return false;
  auto it = m_value->find(key);
  return it != m_value->end() && !it->is_null();
}

JsonField JsonField::member(const char* key, const std::string& expected) const {
  if (m_value->is_object())
    if (auto it = m_value->find(key); it != m_value->end()) return JsonField(*it, m_file, path_of(key));
  throw_error(m_file, path_of(key), expected.empty() ? std::string("missing") : "missing; " + expected);
}

std::optional<JsonField> JsonField::find(const char* key) const {
  if (!has(key)) return std::nullopt;
  return JsonField(*m_value->find(key), m_file, path_of(key));
}

JsonField JsonField::element(size_t i) const {
  return JsonField((*m_value)[i], m_file, m_field + "[" + std::to_string(i) + "]");
}

double JsonField::number() const {
  if (!m_value->is_number()) fail("expected a number, got " + m_value->dump());
  const double x = m_value->get<double>();
  if (!std::isfinite(x)) fail("expected a finite number");
  return x;
}

double JsonField::number(double lo, double hi) const {
  if (!m_value->is_number()) fail("expected a number, got " + m_value->dump());
  const double x = m_value->get<double>();
  if (!std::isfinite(x) || x < lo || x > hi)
    fail("expected a number in [" + json(lo).dump() + ", " + json(hi).dump() + "], got " + m_value->dump());
  return x;
}

int64_t JsonField::integer(int64_t lo, int64_t hi) const {
  const json& v = *m_value;
  int64_t value = 0;
  if (v.is_number_integer()) {
    value = v.get<int64_t>();
  } else if (v.is_number_float() && std::floor(v.get<double>()) == v.get<double>() && std::abs(v.get<double>()) < 9e15) {
    value = static_cast<int64_t>(v.get<double>());
  } else {
    fail("expected an integer in " + std::to_string(lo) + ".." + std::to_string(hi) + ", got " + v.dump());
  }
  if (value < lo || value > hi) fail("expected " + std::to_string(lo) + ".." + std::to_string(hi) + ", got " + v.dump());
  return value;
}

bool JsonField::boolean() const {
  if (!m_value->is_boolean()) fail("expected true or false, got " + m_value->dump());
  return m_value->get<bool>();
}

bool JsonField::flag() const {
  if (m_value->is_number()) return m_value->get<double>() != 0;
  return boolean();
}

std::string JsonField::string() const {
  if (!m_value->is_string()) fail("expected a string, got " + m_value->dump());
  return m_value->get<std::string>();
}

std::vector<double> JsonField::numbers(size_t n) const {
  if (!m_value->is_array() || m_value->size() != n)
    fail("expected an array of " + std::to_string(n) + " numbers, got " + m_value->dump());
  std::vector<double> out(n);
  for (size_t i = 0; i < n; ++i) out[i] = element(i).number();
  return out;
}

const json& JsonField::object(const std::string& what) const {
  if (!m_value->is_object()) fail("expected " + what);
  return *m_value;
}

const json& JsonField::array(const std::string& what) const {
  if (!m_value->is_array()) fail("expected " + what);
  return *m_value;
}

void JsonField::reject_unknown(std::initializer_list<const char*> known, const char* except,
                               const std::string& word) const {
  if (!m_value->is_object()) return;
  std::string list;
  for (const char* k : known) list += (list.empty() ? "" : ", ") + std::string(k);
  for (auto it = m_value->begin(); it != m_value->end(); ++it) {
    if (except && it.key() == except) continue;
    bool ok = false;
    for (const char* k : known) ok = ok || it.key() == k;
    if (!ok) throw_error(m_file, path_of(it.key()), word + "; expected one of: " + list);
  }
}

}  // namespace pleno
