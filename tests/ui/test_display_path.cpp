// Paths as the panels show them (ui/display_path.h): no build-machine folders in the window.
#include <gtest/gtest.h>

#include <filesystem>

#include "ui/display_path.h"

namespace pleno::ui {
namespace {

TEST(DisplayPath, InsideTheWorkingFolderRelativeToIt) {
  EXPECT_EQ(shorten_paths("loaded snapshot /tmp/build/gui/s.pleno", "/tmp/build", "/root"), "loaded snapshot gui/s.pleno");
  EXPECT_EQ(shorten_paths("/tmp/build/a.png", "/tmp/build/", ""), "a.png");  // a trailing slash is the same folder
  EXPECT_EQ(shorten_paths("saved '/w/x' and (/w/y)", "/w", ""), "saved 'x' and (y)");
}

TEST(DisplayPath, InsideHomeFromTilde) {
  EXPECT_EQ(shorten_paths("wrote /home/ann/shots/a.png", "/tmp", "/home/ann"), "wrote ~/shots/a.png");
  // The working folder inside home: relative to the working folder first.
  EXPECT_EQ(shorten_paths("/home/ann/w/a /home/ann/b", "/home/ann/w", "/home/ann"), "a ~/b");
}

TEST(DisplayPath, OtherPathsAndLookAlikesStay) {
  EXPECT_EQ(shorten_paths("/tmp/buildx/a.png", "/tmp/build", ""), "/tmp/buildx/a.png");  // another folder
  EXPECT_EQ(shorten_paths("x/tmp/build/a", "/tmp/build", ""), "x/tmp/build/a");          // not a path start
  EXPECT_EQ(shorten_paths("builtin:default", "/", "/"), "builtin:default");
  EXPECT_EQ(shorten_paths("/etc/passwd", "/", ""), "/etc/passwd");  // the root folder is no prefix
  EXPECT_EQ(shorten_paths("in /tmp/build/ only", "/tmp/build", ""), "in /tmp/build/ only");
  EXPECT_EQ(shorten_paths("", "/a", "/b"), "");
}

TEST(DisplayPath, FieldsGetPathsRelativeToTheWorkingFolder) {
  const std::string cwd = std::filesystem::current_path().string();
  EXPECT_EQ(relative_to_working_dir(cwd + "/runs/view.pleno"), "runs/view.pleno");
  EXPECT_EQ(relative_to_working_dir("runs/view.pleno"), "runs/view.pleno");
  EXPECT_EQ(relative_to_working_dir(cwd + "x/view.pleno"), cwd + "x/view.pleno");
  EXPECT_EQ(relative_to_working_dir("builtin:default"), "builtin:default");
}

}  // namespace
}  // namespace pleno::ui
