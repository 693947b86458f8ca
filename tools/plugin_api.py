#!/usr/bin/env python3
"""The plugin boundary: which frmdem headers a plugin sees, and whether they
changed since kPluginApiVersion was last set.

  tools/plugin_api.py            check (exit 1 with what to do when it fails)
  tools/plugin_api.py --update   record the present headers and digest

The headers are those frmdem/plugin/plugin.hpp includes, directly or not,
and those the shipped plugins include themselves (kernel/random.hpp: a
strength drawn by a plugin follows the core's streams).
Their digest is over their code with comments and blank space taken out, so
a comment changes nothing. It is recorded with the API version in
core/include/frmdem/plugin/api.txt: a change to these headers fails the check
until someone decides whether it breaks plugins built before (then bump
kPluginApiVersion in plugin.hpp) and records the new digest with --update.
"""
import hashlib
import pathlib
import re
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
INCLUDE = ROOT / "core" / "include"
RECORD = INCLUDE / "frmdem" / "plugin" / "api.txt"
ENTRY = "frmdem/plugin/plugin.hpp"


def boundary_headers():
    seen, todo = set(), [ENTRY]
    for src in (ROOT / "plugins").rglob("*"):
        if src.suffix in (".cpp", ".hpp"):
            todo += re.findall(r'^\s*#\s*include\s*<(frmdem/[^>]+)>', src.read_text(), flags=re.M)
    while todo:
        h = todo.pop()
        if h in seen:
            continue
        seen.add(h)
        text = (INCLUDE / h).read_text()
        todo += re.findall(r'^\s*#\s*include\s*<(frmdem/[^>]+)>', text, flags=re.M)
    return sorted(seen)


def code_of(text):
    text = re.sub(r"/\*.*?\*/", " ", text, flags=re.S)
    text = re.sub(r"//[^\n]*", " ", text)
    return " ".join(text.split())


def digest(headers):
    h = hashlib.sha256()
    for name in headers:
        h.update(name.encode() + b"\0" + code_of((INCLUDE / name).read_text()).encode() + b"\0")
    return h.hexdigest()


def api_version():
    m = re.search(r"kPluginApiVersion\s*=\s*(\d+)", (INCLUDE / ENTRY).read_text())
    return int(m.group(1))


def read_record():
    rec = {}
    for line in RECORD.read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            key, _, value = line.partition(" ")
            rec[key] = value.strip()
    return rec


def main():
    headers, version = boundary_headers(), api_version()
    if "--update" in sys.argv:
        RECORD.write_text(
            "# The plugin boundary (tools/plugin_api.py): the headers a plugin sees,\n"
            "# their digest (code without comments) and the API version that covers them.\n"
            f"version {version}\nsha256 {digest(headers)}\nheaders {' '.join(headers)}\n")
        print(f"recorded plugin API {version}: {len(headers)} headers")
        return 0
    rec = read_record()
    problems = []
    if rec.get("headers", "").split() != headers:
        problems.append(f"the plugin headers are now {' '.join(headers)}; recorded: {rec.get('headers')}")
    if rec.get("sha256") != digest(headers):
        problems.append("the plugin headers' code changed since the API version was recorded")
    if rec.get("version") != str(version):
        problems.append(f"kPluginApiVersion is {version}, recorded {rec.get('version')}")
    for p in problems:
        print(p)
    if problems:
        print("If the change breaks plugins built before it (a virtual function, a struct's layout, a signature), "
              "bump kPluginApiVersion in core/include/frmdem/plugin/plugin.hpp; then run tools/plugin_api.py --update "
              "and commit core/include/frmdem/plugin/api.txt with the change.")
        return 1
    print(f"plugin API {version}: {len(headers)} headers, unchanged")
    return 0


if __name__ == "__main__":
    sys.exit(main())
