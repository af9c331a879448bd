#include "ui/display_path.h"

#include <cstdlib>
#include <filesystem>

namespace pleno::ui {

namespace {

bool starts_path(const std::string& text, size_t at) {
  if (at == 0) return true;
  const char c = text[at - 1];
  return c == ' ' || c == '\'' || c == '"' || c == '(' || c == '=';
}

// Replaces `prefix` + "/" with `with` wherever a path starts.
std::string replace_prefix(const std::string& text, std::string prefix, const std::string& with) {
  while (prefix.size() > 1 && prefix.back() == '/') prefix.pop_back();
  if (prefix.empty() || prefix == "/") return text;
  prefix += '/';
  std::string out;
  size_t from = 0;
  for (size_t at = text.find(prefix); at != std::string::npos; at = text.find(prefix, at + 1)) {
    if (!starts_path(text, at) || at + prefix.size() >= text.size() || text[at + prefix.size()] == ' ') continue;
    out.append(text, from, at - from);
    out += with;
    from = at + prefix.size();
  }
  out.append(text, from, std::string::npos);
  return out;
}

std::string working_dir() {
  std::error_code ec;
  const std::filesystem::path p = std::filesystem::current_path(ec);
  return ec ? std::string() : p.string();
}

}  // namespace

std::string shorten_paths(const std::string& text, const std::string& cwd, const std::string& home) {
  return replace_prefix(replace_prefix(text, cwd, ""), home, "~/");
}

std::string shown_paths(const std::string& text) {
  static const std::string cwd = working_dir();
  static const std::string home = std::getenv("HOME") ? std::getenv("HOME") : "";
  return shorten_paths(text, cwd, home);
}

std::string relative_to_working_dir(const std::string& path) {
  static const std::string cwd = working_dir();
  if (cwd.empty() || cwd == "/" || path.size() <= cwd.size() + 1 || path.compare(0, cwd.size(), cwd) != 0 ||
      path[cwd.size()] != '/')
    return path;
  return path.substr(cwd.size() + 1);
}

}  // namespace pleno::ui
