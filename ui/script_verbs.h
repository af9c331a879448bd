#pragma once
// The verbs of the viewer's script language (ui/script.h) as tables: each verb's name, argument
// synopsis and help stand beside its implementation, so the list `pleno view --script-help`
// prints is the list the runner knows. Three tables, looked up in this order:
//   script_runner_verbs()   ui/script.cpp       waits, keys and the pointer (the runner itself)
//   Viewer::script_verbs()  ui/script_verbs.cpp settings, session, screenshots, expectations
//   path_script_verbs()     ui/path_editor.cpp  the camera-path editor and its render jobs
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "ui/script.h"

namespace pleno::ui {

// One verb. `run` is called every frame until the result is done (frame counts the calls, 0
// first); a result with an error fails the action (the runner reports file, line and verb).
template <class Context>
struct ScriptVerb {
  std::string_view name;
  std::string_view synopsis;  // the arguments, e.g. "N [T]"; "" for none
  std::string_view help;
  ScriptHost::Result (*run)(Context& context, const ScriptAction& action, int frame);
};

template <class Context>
const ScriptVerb<Context>* find_script_verb(std::span<const ScriptVerb<Context>> table, std::string_view name) {
  for (const ScriptVerb<Context>& v : table)
    if (v.name == name) return &v;
  return nullptr;
}

// The runner's own verbs (ui/script.cpp).
std::span<const ScriptVerb<ScriptStep>> script_runner_verbs();

struct ScriptVerbHelp {
  std::string_view group;  // "runner", "viewer", "camera path"
  std::string_view name, synopsis, help;
};
// Every verb of the three tables, in lookup order.
std::vector<ScriptVerbHelp> script_verb_help();
// The text `pleno view --script-help` prints.
std::string script_help_text();

}  // namespace pleno::ui
