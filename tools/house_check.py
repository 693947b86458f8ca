#!/usr/bin/env python3
"""The house's size limits: source files, functions and docs.

  tools/house_check.py [ROOT]

- no C++ file in core/ or apps/ over 700 lines;
- no function there over 150 lines, except those whose definition is
  preceded by a comment holding `house: long function` (with the reason);
- no room of core/ including a room above it (config, then kernel and
  the plugin API, then measure, io and run), and no kernel, plugin-API or
  config header (but config/yaml.hpp) including YAML, JSON, VTK or OpenVDB;
- docs/validation.md under 40 KB, docs/ under 150 KB outside
  docs/notebook/ and images.

Functions are found by their braces: a block opened at namespace or class
scope after a `)` (with qualifiers) or a lambda's `]`/`)`; what a function
holds (lambdas, local classes) counts toward it. Comments and string
literals are skipped. Prints every breach and exits 1 if there is one.
"""
import pathlib
import re
import sys

MAX_FILE_LINES = 700
MAX_FUNCTION_LINES = 150
MAX_VALIDATION_BYTES = 40 * 1024
MAX_DOCS_BYTES = 150 * 1024
EXEMPT = "house: long function"
ROOMS = {"config": 0, "kernel": 1, "plugin": 1, "measure": 2, "io": 3, "run": 4}
IO_LIBRARIES = re.compile(r'#\s*include\s*<(yaml-cpp/|nlohmann/|vtk|openvdb/)')
SOURCES = ("core", "apps")
SUFFIXES = {".cpp", ".hpp", ".h", ".cc"}

# What may stand between a parameter list and a function body.
TAIL = re.compile(r"(\)|\])\s*(const|override|final|noexcept|mutable|volatile|&|&&|\s|->\s*[\w:<>,&*\s]+|"
                  r"requires[^{]*)*$")
INIT_LIST = re.compile(r"\)\s*:\s*[\w:]+[({]")


def code_only(text):
    """The text with comments and string/char literals blanked (newlines kept)."""
    out, i, n = [], 0, len(text)
    while i < n:
        c = text[i]
        if text.startswith("//", i):
            j = text.find("\n", i)
            j = n if j < 0 else j
            out.append(" " * (j - i))
            i = j
        elif text.startswith("/*", i):
            j = text.find("*/", i + 2)
            j = n if j < 0 else j + 2
            out.append(re.sub(r"[^\n]", " ", text[i:j]))
            i = j
        elif text.startswith('R"', i):
            m = re.match(r'R"([^(]*)\(', text[i:])
            end = text.find(")" + m.group(1) + '"', i) if m else -1
            j = n if end < 0 else end + len(m.group(1)) + 2
            out.append(re.sub(r"[^\n]", " ", text[i:j]))
            i = j
        elif c in "\"'":
            j = i + 1
            while j < n and text[j] != c:
                j += 2 if text[j] == "\\" else 1
            out.append(c + re.sub(r"[^\n]", " ", text[i + 1:j]) + c)
            i = j + 1
        else:
            out.append(c)
            i += 1
    return "".join(out)


def functions(path):
    """(name line, first line, last line) of each function defined in a file."""
    raw = path.read_text()
    text = code_only(raw)
    lines = raw.splitlines()
    found = []
    stack = []  # per open brace: (is_function, start offset)
    for m in re.finditer(r"[{}]", text):
        if m.group() == "{":
            inside = any(f for f, _ in stack)
            before = text[max(0, m.start() - 400):m.start()]
            head = before[before.rfind(";") + 1:] if ";" in before else before
            head = head[head.rfind("}") + 1:] if "}" in head else head
            is_fn = not inside and bool(TAIL.search(head.rstrip()) or INIT_LIST.search(head)) and \
                not re.search(r"\b(if|for|while|switch|catch)\s*\(", head)
            stack.append((is_fn, m.start()))
        elif stack:
            is_fn, start = stack.pop()
            if is_fn:
                first = text.count("\n", 0, start) + 1
                last = text.count("\n", 0, m.start()) + 1
                # The signature's first line: back to the end of the previous statement.
                sig = first
                while sig > 1 and lines[sig - 2].strip() and not re.search(r"[;{}]\s*$|^\s*(//|#)", lines[sig - 2]):
                    sig -= 1
                found.append((sig, first, last))
    return found, lines


def exempt(lines, sig):
    """A `house: long function` comment in the comment block just above the definition."""
    k = sig - 2
    while k >= 0 and lines[k].strip().startswith("//"):
        if EXEMPT in lines[k]:
            return True
        k -= 1
    return False


def room_breaches(root):
    """Includes of a room above, and I/O libraries in the lower rooms' headers."""
    out = []
    for base in (root / "core" / "include" / "frmdem", root / "core" / "src"):
        for path in sorted(base.rglob("*")):
            if path.suffix not in SUFFIXES or not path.is_file():
                continue
            room = path.relative_to(base).parts[0]
            if room not in ROOMS:
                continue
            rel = path.relative_to(root)
            text = path.read_text()
            for m in re.finditer(r'#\s*include\s*[<"](?:frmdem/)?(\w+)/', text):
                other = m.group(1)
                if other in ROOMS and ROOMS[other] > ROOMS[room]:
                    out.append(f"{rel}: the {room} room includes the {other} room, which is above it")
            header = path.suffix == ".hpp" and base.name == "frmdem"
            if header and ROOMS[room] <= 1 and path.name != "yaml.hpp" and IO_LIBRARIES.search(text):
                out.append(f"{rel}: a {room} header includes {IO_LIBRARIES.search(text).group(1)}")
    return out


def main():
    root = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else pathlib.Path(__file__).resolve().parent.parent)
    breaches = []
    for top in SOURCES:
        for path in sorted((root / top).rglob("*")):
            if path.suffix not in SUFFIXES or not path.is_file():
                continue
            rel = path.relative_to(root)
            fns, lines = functions(path)
            if len(lines) > MAX_FILE_LINES:
                breaches.append(f"{rel}: {len(lines)} lines (limit {MAX_FILE_LINES})")
            for sig, first, last in fns:
                length = last - sig + 1
                if length > MAX_FUNCTION_LINES and not exempt(lines, sig):
                    breaches.append(f"{rel}:{sig}: a function of {length} lines (limit {MAX_FUNCTION_LINES}): "
                                    f"{lines[sig - 1].strip()[:80]}")
    breaches += room_breaches(root)
    docs = root / "docs"
    if docs.is_dir():
        val = docs / "validation.md"
        if val.exists() and val.stat().st_size > MAX_VALIDATION_BYTES:
            breaches.append(f"docs/validation.md: {val.stat().st_size} bytes (limit {MAX_VALIDATION_BYTES})")
        total = sum(p.stat().st_size for p in docs.rglob("*") if p.is_file() and p.suffix == ".md"
                    and "notebook" not in p.relative_to(docs).parts)
        if total > MAX_DOCS_BYTES:
            breaches.append(f"docs/: {total} bytes of text outside docs/notebook/ (limit {MAX_DOCS_BYTES})")
    for b in breaches:
        print(b)
    print(f"house_check: {len(breaches)} breach(es)")
    return 1 if breaches else 0


if __name__ == "__main__":
    sys.exit(main())
