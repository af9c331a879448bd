#pragma once
// Paths as the panels show them: inside the working folder relative to it, inside the home
// folder from ~/, so the window (and the screenshots made of it) says which file without the
// machine's folder layout. Display only, except where noted: a path relative to the working
// folder names the same file, so an editable field may hold it.
#include <string>

namespace pleno::ui {

// Every absolute path in `text` that starts with `cwd` + "/" loses that prefix, and then every
// one that starts with `home` + "/" has it replaced by "~/". A path starts the text or follows a
// space, a quote, '(' or '='. An empty `cwd` or `home` (or "/") is skipped.
std::string shorten_paths(const std::string& text, const std::string& cwd, const std::string& home);
// With the process's working folder and $HOME (read once).
std::string shown_paths(const std::string& text);
// A path relative to the working folder when it lies inside it, else the path as it is (the same
// file either way, for fields the user can edit and load from).
std::string relative_to_working_dir(const std::string& path);

}  // namespace pleno::ui
