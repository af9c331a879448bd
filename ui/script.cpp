#include "ui/script.h"

#include <cstdio>
#include <sstream>

#include "core/util/error.h"
#include "ui/gl.h"

namespace pleno::ui {

namespace {
constexpr int kDragFrames = 12;

}  // namespace

double ScriptAction::num(size_t i, double fallback) const {
  if (i >= args.size()) return fallback;
  try {
    return std::stod(args[i]);
  } catch (const std::exception&) {
    throw Error("expected a number, got '" + args[i] + "'");
  }
}

std::vector<ScriptAction> parse_script(const std::string& text, const std::string& name) {
  std::vector<ScriptAction> out;
  std::istringstream in(text);
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (const size_t hash = line.find('#'); hash != std::string::npos) line.resize(hash);
    std::istringstream words(line);
    ScriptAction a;
    a.line = n;
    if (!(words >> a.verb)) continue;
    for (std::string w; words >> w;) a.args.push_back(w);
    out.push_back(std::move(a));
  }
  if (out.empty()) throw Error(error_text(name, "", "the script has no actions"));
  return out;
}

int key_from_name(const std::string& k) {
  if (k.size() == 1) {
    const char c = k[0];
    if (c >= 'a' && c <= 'z') return GLFW_KEY_A + (c - 'a');
    if (c >= 'A' && c <= 'Z') return GLFW_KEY_A + (c - 'A');
    if (c >= '0' && c <= '9') return GLFW_KEY_0 + (c - '0');
    if (c == '[') return GLFW_KEY_LEFT_BRACKET;
    if (c == ']') return GLFW_KEY_RIGHT_BRACKET;
  }
  if (k == "space") return GLFW_KEY_SPACE;
  if (k == "escape") return GLFW_KEY_ESCAPE;
  if (k == "enter") return GLFW_KEY_ENTER;
  if (k == "tab") return GLFW_KEY_TAB;
  if (k == "left") return GLFW_KEY_LEFT;
  if (k == "right") return GLFW_KEY_RIGHT;
  if (k == "up") return GLFW_KEY_UP;
  if (k == "down") return GLFW_KEY_DOWN;
  if (k == "pageup") return GLFW_KEY_PAGE_UP;
  if (k == "pagedown") return GLFW_KEY_PAGE_DOWN;
  if (k == "shift") return GLFW_KEY_LEFT_SHIFT;
  if (k.size() >= 2 && (k[0] == 'f' || k[0] == 'F')) {
    const int f = std::atoi(k.c_str() + 1);
    if (f >= 1 && f <= 12) return GLFW_KEY_F1 + f - 1;
  }
  return -1;
}

ScriptRunner::ScriptRunner(std::vector<ScriptAction> actions, std::string name)
    : m_actions(std::move(actions)), m_name(std::move(name)) {}

void ScriptRunner::fail(const ScriptAction& a, const std::string& message) {
  const std::string text = m_name + ":" + std::to_string(a.line) + ": " + a.verb + ": " + message;
  std::fprintf(stderr, "pleno view: script: %s\n", text.c_str());
  m_failures.push_back(text);
}

void ScriptRunner::tick(ScriptHost& host, double now) {
  // A bounded number of instant actions per frame keeps the UI drawing between them.
  for (int budget = 0; budget < 16 && !finished(); ++budget) {
    const ScriptAction& a = m_actions[m_index];
    if (!m_started) {
      m_started = true;
      m_frames = 0;
      m_start_time = now;
      m_start_step = host.script_training_step();
    }
    bool done = true;
    try {
      done = run(host, a, now);
    } catch (const std::exception& e) {
      fail(a, e.what());
      done = true;
    }
    if (!done) {
      ++m_frames;
      return;
    }
    ++m_index;
    m_started = false;
  }
}

bool ScriptRunner::run(ScriptHost& host, const ScriptAction& a, double now) {
  const double elapsed = now - m_start_time;
  if (a.verb == "wait") return m_frames >= int(a.num(0, 1));
  if (a.verb == "wait_seconds") return elapsed >= a.num(0, 1);
  if (a.verb == "wait_steps" || a.verb == "wait_refined" || a.verb == "wait_idle") {
    const double timeout = a.num(a.verb == "wait_steps" ? 1 : 0, a.verb == "wait_steps" ? 120 : 60);
    bool ok = false;
    if (a.verb == "wait_steps") ok = host.script_training_step() - m_start_step >= int64_t(a.num(0, 1));
    else if (a.verb == "wait_refined") ok = m_frames > 1 && host.script_render_refined();
    else ok = m_frames > 1 && host.script_session_idle();
    if (ok && a.verb == "wait_refined")  // the time to a refined view after the camera stopped (bench.script)
      std::printf("pleno view: script: wait_refined: refined after %.2f s\n", elapsed);
    if (ok) return true;
    if (elapsed > timeout) {
      fail(a, "timed out after " + std::to_string(int(timeout)) + " s");
      return true;
    }
    return false;
  }
  if (a.verb == "press" || a.verb == "hold") {
    const int key = key_from_name(a.args.empty() ? "" : a.args[0]);
    if (key < 0) throw Error("unknown key '" + (a.args.empty() ? std::string() : a.args[0]) + "'");
    const int frames = a.verb == "hold" ? std::max(1, int(a.num(1, 1))) : 1;
    if (m_frames < frames) {
      host.script_key(key, true);
      return false;
    }
    host.script_key(key, false);
    return m_frames > frames;  // one frame with the key up, so the release is seen
  }
  if (a.verb == "move") {
    host.script_mouse(float(a.num(0, 0)), float(a.num(1, 0)));
    return m_frames >= 1;
  }
  if (a.verb == "click" || a.verb == "drag" || a.verb == "scroll") {
    const float x0 = float(a.num(0, 0)), y0 = float(a.num(1, 0));
    if (a.verb == "scroll") {
      if (m_frames == 0) {
        host.script_mouse(x0, y0);
        return false;
      }
      host.script_wheel(float(a.num(2, 1)));
      return true;
    }
    int button = 0;
    if (a.verb == "drag" && a.args.size() > 4) button = a.args[4] == "right" ? 1 : a.args[4] == "middle" ? 2 : 0;
    const float x1 = a.verb == "drag" ? float(a.num(2, x0)) : x0;
    const float y1 = a.verb == "drag" ? float(a.num(3, y0)) : y0;
    const int moves = a.verb == "drag" ? std::max(1, int(a.num(5, kDragFrames))) : 0;
    // Frame 0: move there; 1: press; 2..moves+1: move; then release; then one idle frame.
    if (m_frames == 0) host.script_mouse(x0, y0);
    else if (m_frames == 1) host.script_button(button, true);
    else if (m_frames < moves + 2) {
      const float f = float(m_frames - 1) / float(moves);
      host.script_mouse(x0 + (x1 - x0) * f, y0 + (y1 - y0) * f);
    } else if (m_frames == moves + 2) host.script_button(button, false);
    else return true;
    return false;
  }
  const ScriptHost::Result r = host.script_command(a, m_frames);
  if (!r.error.empty()) fail(a, r.error);
  return r.done || !r.error.empty();
}

}  // namespace pleno::ui
