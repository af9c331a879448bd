#include "core/nn/encoding_config.h"

#include "core/util/error.h"

namespace pleno {

ConfigReader::ConfigReader(const nlohmann::json& config, std::string type)
    : m_config(config), m_field(config, std::move(type)) {
  if (!m_config.is_object()) m_field.fail("expected a JSON object, got " + m_config.dump());
}

void ConfigReader::fail(const std::string& field, const std::string& message) const {
  throw_error(m_field.file(), field, message);
}

int64_t ConfigReader::get_int(const std::string& field, int64_t fallback, int64_t lo, int64_t hi) const {
  if (!m_config.contains(field)) return fallback;
  return m_field.member(field.c_str()).integer(lo, hi);
}

double ConfigReader::get_double(const std::string& field, double fallback, double lo, double hi) const {
  if (!m_config.contains(field)) return fallback;
  return m_field.member(field.c_str()).number(lo, hi);
}

bool ConfigReader::get_bool(const std::string& field, bool fallback) const {
  if (!m_config.contains(field)) return fallback;
  return m_field.member(field.c_str()).boolean();
}

void ConfigReader::reject_unknown(std::initializer_list<const char*> known) const { m_field.reject_unknown(known); }

}  // namespace pleno
