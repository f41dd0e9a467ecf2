#!/usr/bin/env python3
"""docs/architecture.md is true to the code (issue 16, item 1).

1. Every header under src/semvis/<layer>/ is listed in the `files` column of a row of that
   layer in the layer table (a row's layer is its first cell up to a colon: "track: ROI planning"
   is track), and every header the table lists exists.
2. Every layer folder has a row, and every row names a layer folder (python and apps aside).
3. No file of a layer includes a header of a layer below it in the table: a layer uses only the
   layers above it. Tests and benchmarks are held to the same rule, except that they may use the
   simulated series of eval/ (test support that is never installed).
Prints one line per violation and exits 1 if there is any.

Usage: architecture_test.py SOURCE_DIR
"""
import pathlib
import re
import sys


def read_table(doc):
    """Rows of the layer table as (layer, set of file names), in table order."""
    rows = []
    in_table = False
    for line in doc.read_text().splitlines():
        if line.startswith("| layer |"):
            in_table = True
            continue
        if in_table and line.startswith("|---"):
            continue
        if in_table and not line.startswith("|"):
            break
        if in_table:
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            layer = cells[0].split(":")[0].strip()
            files = set(" ".join(re.findall(r"`([^`]*)`", cells[2])).split())
            rows.append((layer, files))
    return rows


def main():
    root = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else ".")
    src = root / "src" / "semvis"
    rows = read_table(root / "docs" / "architecture.md")
    if not rows:
        print("architecture_test: no layer table in docs/architecture.md")
        return 1
    order = []
    listed = {}
    for layer, files in rows:
        if layer not in order:
            order.append(layer)
        listed.setdefault(layer, set()).update(files)
    problems = []
    folders = sorted(p.name for p in src.iterdir() if p.is_dir())
    for folder in folders:
        if folder not in listed:
            problems.append(f"src/semvis/{folder}/ has no row in docs/architecture.md")
            continue
        headers = {p.name for p in (src / folder).glob("*.h")}
        for h in sorted(headers - listed[folder]):
            problems.append(f"src/semvis/{folder}/{h} is not listed in the {folder} row(s)")
        for h in sorted(f for f in listed[folder] if f.endswith(".h") and "/" not in f
                        and "*" not in f and "<" not in f):
            if h not in headers:
                problems.append(f"docs/architecture.md lists {folder}/{h}, which does not exist")
    for layer in order:
        if layer not in folders and layer not in ("python",):
            problems.append(f"docs/architecture.md has a row for '{layer}', which is no folder "
                            "of src/semvis")
    rank = {layer: i for i, layer in enumerate(order)}
    include = re.compile(r'^\s*#\s*include\s+"semvis/([a-z_]+)/([^"]+)"', re.M)
    for folder in folders:
        if folder not in rank:
            continue
        for path in sorted((src / folder).iterdir()):
            if path.suffix not in (".h", ".cc"):
                continue
            for used, header in include.findall(path.read_text(errors="replace")):
                if used not in rank:
                    problems.append(f"{path.relative_to(root)} includes semvis/{used}/{header}: "
                                    f"'{used}' is no layer of docs/architecture.md")
                elif used == "eval" and path.stem.endswith(("_test", "_bench")):
                    continue  # tests and benchmarks may use eval's simulated series
                elif rank[used] > rank[folder]:
                    problems.append(f"{path.relative_to(root)} includes semvis/{used}/{header}: "
                                    f"layer {folder} may not use the higher layer {used}")
    for p in problems:
        print("architecture_test:", p)
    print(f"architecture_test: {len(order)} layers, {len(problems)} problem(s)")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
