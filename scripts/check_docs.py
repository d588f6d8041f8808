#!/usr/bin/env python3
"""Checks the repository's Markdown: every link stays inside the repository — it resolves
(files, folders and `#anchors` of Markdown headings) and never climbs out of its own folder
with `..` — nothing links to the web, and the
README stays a front door (at most 200 lines). Run by scripts/test.sh; prints one line per
problem and exits non-zero if there is any."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
README_MAX_LINES = 200
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
REFERENCE = re.compile(r"^\s*\[[^\]]+\]:\s*(\S+)", re.MULTILINE)
AUTOLINK = re.compile(r"<([a-z][a-z0-9+.-]*:[^>\s]+)>", re.IGNORECASE)
SCHEME = re.compile(r"^[a-z][a-z0-9+.-]*:", re.IGNORECASE)
FENCE = re.compile(r"^(```|~~~).*?^\1", re.MULTILINE | re.DOTALL)


def markdown_files() -> list[Path]:
    out = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard", "*.md"],
        cwd=ROOT, check=True, capture_output=True, text=True,
    ).stdout
    return [ROOT / line for line in out.splitlines() if line and (ROOT / line).is_file()]


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to dashes."""
    text = re.sub(r"[`*_]", "", heading.strip().lower())
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    text = FENCE.sub("", path.read_text(encoding="utf-8"))
    return {slug(m.group(1)) for m in re.finditer(r"^#{1,6}\s+(.*)$", text, re.MULTILINE)}


def check(path: Path) -> list[str]:
    text = FENCE.sub("", path.read_text(encoding="utf-8"))
    rel = path.relative_to(ROOT)
    targets = LINK.findall(text) + REFERENCE.findall(text) + AUTOLINK.findall(text)
    problems = []
    for target in targets:
        if SCHEME.match(target):
            problems.append(f"{rel}: `{target}` leaves the repository (a web link)")
            continue
        file_part, _, anchor = target.partition("#")
        if ".." in Path(file_part).parts:
            problems.append(f"{rel}: `{target}` climbs out of its folder (name the file in code instead)")
            continue
        resolved = (path.parent / file_part).resolve() if file_part else path
        if ROOT != resolved and ROOT not in resolved.parents:
            problems.append(f"{rel}: `{target}` leaves the repository")
            continue
        if not resolved.exists():
            problems.append(f"{rel}: `{target}` does not exist")
            continue
        if anchor and resolved.suffix == ".md" and anchor not in anchors(resolved):
            problems.append(f"{rel}: `{target}`: no heading `#{anchor}` in {resolved.relative_to(ROOT)}")
    return problems


def main() -> int:
    problems = []
    for path in markdown_files():
        problems += check(path)
    readme = ROOT / "README.md"
    lines = len(readme.read_text(encoding="utf-8").splitlines())
    if lines > README_MAX_LINES:
        problems.append(f"README.md: {lines} lines, more than {README_MAX_LINES}")
    for p in problems:
        print(p)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
