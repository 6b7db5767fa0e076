"""Doxygen input filter for include/adaptenv/*.h (docs/Doxyfile.in).

The headers use plain C comments, so that they read the same everywhere.
This turns them into documentation blocks on the fly, without changing the
files: the opening comment documents the file, a comment after code on the
same line documents that member, any other comment what follows it. Inside
comments, characters Doxygen would take as commands or HTML are escaped.
"""
import re
import sys

ESCAPE = {"\\": "\\\\", "@": "\\@", "<": "\\<", ">": "\\>", "&": "\\&", "#": "\\#", "%": "\\%"}
TOKEN = re.compile(r'/\*.*?\*/|//[^\n]*|"(?:\\.|[^"\\\n])*"|\'(?:\\.|[^\'\\\n])*\'', re.S)


def convert(text):
    out, pos, first = [], 0, True
    for m in TOKEN.finditer(text):
        out.append(text[pos:m.start()])
        tok = m.group(0)
        pos = m.end()
        if not tok.startswith("/*"):
            out.append(tok)
            continue
        body = "".join(ESCAPE.get(c, c) for c in tok[2:-2])
        line_start = text.rfind("\n", 0, m.start()) + 1
        after_code = text[line_start:m.start()].strip() != ""
        if first and not after_code:
            out.append("/** @file\n" + body + "*/")
        elif after_code:
            out.append("/**<" + body + "*/")
        else:
            out.append("/**" + body + "*/")
        first = False
    out.append(text[pos:])
    return "".join(out)


if __name__ == "__main__":
    with open(sys.argv[1], encoding="utf-8") as f:
        sys.stdout.write(convert(f.read()))
