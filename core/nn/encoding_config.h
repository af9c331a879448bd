#pragma once
// Reading encoding configs: every accessor validates one field and throws pleno::Error as
// "<type>: <field>: expected <what>, got <value>", so a bad snapshot or CLI flag names itself.
// The checks are core/util/json.h's JsonField, with the type in the place of the file name.
#include <cstdint>
#include <initializer_list>
#include <nlohmann/json.hpp>
#include <string>

#include "core/util/json.h"

namespace pleno {

class ConfigReader {
 public:
  // `type` prefixes every message (e.g. "hash_grid"); `config` must be a JSON object.
  ConfigReader(const nlohmann::json& config, std::string type);

  // Integer field in [lo, hi]; `fallback` when absent. Accepts integral floats (16.0).
  int64_t get_int(const std::string& field, int64_t fallback, int64_t lo, int64_t hi) const;
  // Number field in [lo, hi]; `fallback` when absent.
  double get_double(const std::string& field, double fallback, double lo, double hi) const;
  bool get_bool(const std::string& field, bool fallback) const;
  bool has(const std::string& field) const { return m_config.contains(field); }
  // Throws naming the first key that is not "type" nor in `known` (catches typos such as
  // "levels" for "n_levels" instead of silently training with a default).
  void reject_unknown(std::initializer_list<const char*> known) const;

  [[noreturn]] void fail(const std::string& field, const std::string& message) const;

 private:
  const nlohmann::json& m_config;
  JsonField m_field;
};

}  // namespace pleno
