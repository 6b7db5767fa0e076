"""Generates the cffi cdef of adaptenv from its public headers (build time).

Nothing of the C API is written twice: the declarations come from running the
C preprocessor over the installed (or source) headers, and the integer
constants from the macros those headers define.

How:
  1. A tiny translation unit includes the umbrella header <adaptenv/adaptenv.h>
     (every core header) plus any optional headers whose library is present
     (<adaptenv/exr.h> for adaptenv_exr).
  2. `cc -E -P -nostdinc` runs it with the system headers replaced by empty
     stubs (stdint.h, stddef.h, ...): cffi knows uint32_t, size_t etc. itself,
     so the output is only adaptenv's own typedefs and prototypes.
     AE_STATIC_DEFINE makes the export macro AE_API empty; any
     __attribute__((...)) / __declspec(...) left over is stripped here.
  3. `cc -E -dM` on the same unit lists the macros; every object-like AE_*
     macro with an integer value becomes `#define AE_NAME ...` in the cdef,
     whose value cffi's API mode takes from the real header when it compiles.

Run it by hand to see the result:
  python3 cdefgen.py INCLUDE_DIR [--exr]
"""
from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
from typing import List, Sequence

# System headers the public headers may include; replaced by empty stubs.
_STUB_HEADERS = ("stdint.h", "stddef.h", "stdarg.h", "stdbool.h", "inttypes.h",
                 "limits.h", "float.h")

# Macros that are not constants of the API.
_SKIP_MACROS = re.compile(r"^(AE_API|AE_EXTERN_C_BEGIN|AE_EXTERN_C_END|AE_STATIC_DEFINE|"
                          r"AE_BUILDING_LIBRARY)$")
_INT_VALUE = re.compile(r"^[\s()0-9a-fA-FxXuUlL<>|&^+*~\-/A-Z_]+$")


def find_compiler() -> List[str]:
    """The C compiler to preprocess with: $CC, else cc, gcc or clang."""
    env = os.environ.get("CC")
    if env:
        return shlex.split(env)
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name)
        if path:
            return [path]
    raise RuntimeError("adaptenv: no C compiler found (set CC)")


def translation_unit(headers: Sequence[str]) -> str:
    return "".join(f"#include <adaptenv/{h}>\n" for h in headers)


def _preprocess(include_dir: str, headers: Sequence[str], extra: Sequence[str]) -> str:
    cc = find_compiler()
    with tempfile.TemporaryDirectory(prefix="adaptenv-cdef-") as tmp:
        stubs = os.path.join(tmp, "stubs")
        os.mkdir(stubs)
        for name in _STUB_HEADERS:
            with open(os.path.join(stubs, name), "w") as f:
                f.write("/* stub: cffi provides the standard types */\n")
        src = os.path.join(tmp, "cdef_tu.c")
        with open(src, "w") as f:
            f.write(translation_unit(headers))
        cmd = cc + ["-E", "-nostdinc", "-I", stubs, "-I", include_dir,
                    "-DAE_STATIC_DEFINE", "-U__GNUC__", "-U__clang__", *extra, src]
        res = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             universal_newlines=True)
        if res.returncode != 0:
            raise RuntimeError("adaptenv: preprocessing the headers failed:\n"
                               + " ".join(cmd) + "\n" + res.stderr)
        return res.stdout


def _strip_balanced(text: str, keyword: str) -> str:
    """Removes `keyword(...)` with balanced parentheses."""
    out = []
    i = 0
    pat = re.compile(r"\b" + re.escape(keyword) + r"\s*\(")
    while True:
        m = pat.search(text, i)
        if not m:
            out.append(text[i:])
            return "".join(out)
        out.append(text[i:m.start()])
        depth = 0
        j = m.end() - 1
        while j < len(text):
            if text[j] == "(":
                depth += 1
            elif text[j] == ")":
                depth -= 1
                if depth == 0:
                    break
            j += 1
        i = j + 1


def declarations(include_dir: str, headers: Sequence[str]) -> str:
    """Typedefs and prototypes of `headers`, ready for ffi.cdef."""
    text = _preprocess(include_dir, headers, ["-P"])
    for kw in ("__attribute__", "__declspec"):
        text = _strip_balanced(text, kw)
    text = re.sub(r"\b(__extension__|__restrict|__inline)\b", "", text)
    lines = [ln.rstrip() for ln in text.splitlines()]
    return "\n".join(ln for ln in lines if ln.strip()) + "\n"


def constants(include_dir: str, headers: Sequence[str]) -> List[str]:
    """`#define AE_NAME ...` lines for the integer macros of the headers."""
    text = _preprocess(include_dir, headers, ["-dM"])
    names = []
    for line in text.splitlines():
        m = re.match(r"#define\s+(AE_[A-Za-z0-9_]*)\s+(.*)$", line)
        if not m:
            continue  # compiler macros, function-like or empty macros
        name, value = m.group(1), m.group(2).strip()
        if _SKIP_MACROS.match(name) or not value or not _INT_VALUE.match(value):
            continue
        if "." in value or '"' in value:
            continue
        names.append(name)
    return [f"#define {n} ..." for n in sorted(set(names))]


def generate(include_dir: str, headers: Sequence[str]) -> str:
    """The complete cdef for `headers` (names relative to include/adaptenv/)."""
    return declarations(include_dir, headers) + "\n".join(constants(include_dir, headers)) + "\n"


def main(argv: Sequence[str]) -> int:
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0 if argv else 2
    headers = ["adaptenv.h"] + (["exr.h"] if "--exr" in argv else [])
    sys.stdout.write(generate(argv[0], headers))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
