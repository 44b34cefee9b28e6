"""Every relative Markdown link of the given files (and of the .md files under the given
folders) points at a file or folder that exists; links inside code are not links. Exits 1
listing the broken ones."""

from __future__ import annotations

import re
import sys
from pathlib import Path

LINK = re.compile(r"(?<!!)\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")


def links(text: str):
    """(line number, target) of every Markdown link outside fenced code and inline code."""
    fenced = False
    for n, line in enumerate(text.splitlines(), 1):
        if line.lstrip().startswith("```"):
            fenced = not fenced
            continue
        if fenced:
            continue
        line = re.sub(r"`[^`]*`", "", line)
        for m in LINK.finditer(line):
            yield n, m.group(1)


def main(args: list[str]) -> int:
    files: list[Path] = []
    for a in args:
        p = Path(a)
        files.extend(sorted(p.rglob("*.md")) if p.is_dir() else [p])
    broken = []
    checked = 0
    for f in files:
        for n, target in links(f.read_text(encoding="utf-8")):
            if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
                continue  # a URL or an anchor on the same page
            path = target.split("#", 1)[0]
            checked += 1
            if not (f.parent / path).exists():
                broken.append(f"{f}:{n}: {target}")
    for b in broken:
        print(f"broken link {b}")
    print(f"{checked} relative links checked in {len(files)} files, {len(broken)} broken")
    return 1 if broken else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
