#!/usr/bin/env python3
"""Fails on a relative link or image in README.md or the book (docs/src/*.md) whose target file
does not exist (web links and in-page anchors are not checked).

    tools/check_links.py
"""
import glob
import os
import re
import sys

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
LINK = re.compile(r"\]\(([^)\s]+)\)")


def main():
    files = [os.path.join(ROOT, "README.md")] + sorted(glob.glob(os.path.join(ROOT, "docs", "src", "**", "*.md"), recursive=True))
    broken = []
    for f in files:
        in_code = False
        for n, line in enumerate(open(f), 1):
            if line.lstrip().startswith("```"):
                in_code = not in_code
            if in_code:
                continue
            for target in LINK.findall(line):
                if re.match(r"^[a-z]+://", target) or target.startswith("#") or target.startswith("mailto:"):
                    continue
                path = target.split("#", 1)[0]
                if not os.path.exists(os.path.normpath(os.path.join(os.path.dirname(f), path))):
                    broken.append(f"{os.path.relpath(f, ROOT)}:{n}: {target}")
    if broken:
        sys.exit("broken links:\n" + "\n".join(broken))
    print(f"{len(files)} files, no broken relative links")


if __name__ == "__main__":
    main()
