#include "core/nn/encoding_config.h"

#include <cmath>

#include "core/util/error.h"

namespace pleno {

ConfigReader::ConfigReader(const nlohmann::json& config, std::string type) : m_config(config), m_type(std::move(type)) {
  if (!m_config.is_object()) throw Error(error_text(m_type, "", "expected a JSON object, got " + m_config.dump()));
}

void ConfigReader::fail(const std::string& field, const std::string& message) const {
  throw Error(error_text(m_type, field, message));
}

int64_t ConfigReader::get_int(const std::string& field, int64_t fallback, int64_t lo, int64_t hi) const {
  const std::string range = "expected an integer in " + std::to_string(lo) + ".." + std::to_string(hi);
  if (!m_config.contains(field)) return fallback;
  const nlohmann::json& v = m_config.at(field);
  int64_t value = 0;
  if (v.is_number_integer()) {
    value = v.get<int64_t>();
  } else if (v.is_number_float() && std::floor(v.get<double>()) == v.get<double>() &&
             std::abs(v.get<double>()) < 9e15) {
    value = static_cast<int64_t>(v.get<double>());
  } else {
    fail(field, range + ", got " + v.dump());
  }
  if (value < lo || value > hi)
    fail(field, "expected " + std::to_string(lo) + ".." + std::to_string(hi) + ", got " + v.dump());
  return value;
}

double ConfigReader::get_double(const std::string& field, double fallback, double lo, double hi) const {
  if (!m_config.contains(field)) return fallback;
  const nlohmann::json& v = m_config.at(field);
  if (!v.is_number()) fail(field, "expected a number, got " + v.dump());
  const double value = v.get<double>();
  if (!std::isfinite(value) || value < lo || value > hi) {
    nlohmann::json a = lo, b = hi;
    fail(field, "expected a number in [" + a.dump() + ", " + b.dump() + "], got " + v.dump());
  }
  return value;
}

bool ConfigReader::get_bool(const std::string& field, bool fallback) const {
  if (!m_config.contains(field)) return fallback;
  const nlohmann::json& v = m_config.at(field);
  if (!v.is_boolean()) fail(field, "expected true or false, got " + v.dump());
  return v.get<bool>();
}

void ConfigReader::reject_unknown(std::initializer_list<const char*> known) const {
  for (auto it = m_config.begin(); it != m_config.end(); ++it) {
    if (it.key() == "type") continue;
    bool ok = false;
    std::string list;
    for (const char* k : known) {
      ok = ok || it.key() == k;
      list += (list.empty() ? "" : ", ") + std::string(k);
    }
    if (!ok) fail(it.key(), "unknown field; expected one of: " + list);
  }
}

}  // namespace pleno
