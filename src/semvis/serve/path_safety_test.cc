#include "semvis/serve/path_safety.h"

#include <gtest/gtest.h>

#include <fstream>

#include "semvis/core/file.h"

namespace semvis {
namespace {

namespace fs = std::filesystem;

// root/{index.html, js/app.js, inner -> js, outer -> /etc, up -> ..}, and root's sibling.
struct Tree {
  fs::path base = fs::temp_directory_path() / ("semvis_path_safety_" + std::to_string(::getpid()));
  fs::path root = base / "root";
  Tree() {
    fs::remove_all(base);
    CreateDirectories(root / "js");
    std::ofstream(root / "index.html") << "<html>";
    std::ofstream(root / "js" / "app.js") << "1";
    std::ofstream(base / "secret.txt") << "no";
    fs::create_directory_symlink(root / "js", root / "inner");
    fs::create_directory_symlink("/etc", root / "outer");
    fs::create_directory_symlink("..", root / "up");
    fs::create_symlink(base / "secret.txt", root / "secret_link.txt");
  }
  ~Tree() { fs::remove_all(base); }
};

TEST(ResolveUnder, FilesInsideTheRoot) {
  Tree t;
  const fs::path root = fs::canonical(t.root);
  EXPECT_EQ(ResolveUnder(t.root, "index.html"), root / "index.html");
  EXPECT_EQ(ResolveUnder(t.root, "js/app.js"), root / "js" / "app.js");
  EXPECT_EQ(ResolveUnder(t.root, "js/./app.js"), root / "js" / "app.js");
  // A symlink that stays inside is followed.
  EXPECT_EQ(ResolveUnder(t.root, "inner/app.js"), root / "js" / "app.js");
  // A folder that does not exist yet (save's target) resolves inside.
  EXPECT_EQ(ResolveUnder(t.root, "new/session"), root / "new" / "session");
  // Still-encoded dots are a plain name (the server decodes once): it stays inside.
  EXPECT_EQ(ResolveUnder(t.root, "%2e%2e/secret.txt"), root / "%2e%2e" / "secret.txt");
}

TEST(ResolveUnder, RefusesEveryWayOut) {
  Tree t;
  for (const char* bad : {"", "..", "../secret.txt", "js/../../secret.txt", "js/..", "/etc/passwd",
                          "//etc/passwd", "js\\..\\..\\secret.txt", "outer/passwd", "up/secret.txt",
                          "secret_link.txt", "inner/../../secret.txt"}) {
    EXPECT_FALSE(ResolveUnder(t.root, bad).has_value()) << bad;
  }
  EXPECT_FALSE(ResolveUnder(t.root, std::string("index.html\0/../x", 16)).has_value());
  EXPECT_FALSE(ResolveUnder(t.base / "missing_root", "index.html").has_value());
}

}  // namespace
}  // namespace semvis
