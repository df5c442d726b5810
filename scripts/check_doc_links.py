#!/usr/bin/env python3
"""Checks the relative links of README.md and docs/*.md.

Usage: check_doc_links.py [ROOT]   (ROOT: the checkout, default the current folder)

Every relative markdown link, `[text](path)`, `[text](path#anchor)`, `[text](#anchor)`,
an image's `![alt](path)`, and a reference definition `[name]: path`, must name a file
(or folder) that exists, relative to the file that links, and an anchor must be the
anchor of a heading of the target file under GitHub's rule: the heading's text in
lower case, every character that is not a letter, digit, space, hyphen or underscore
removed, spaces turned into hyphens, and the second heading of the same anchor given
-1, the third -2, and so on. Links with a scheme (http:, https:, mailto:, ...), links
inside fenced code blocks and inside inline code spans are skipped.

Prints `file:line: broken link ...` for each failure and exits with status 1 when there
is any, 0 otherwise. Standard library only (CTest's doc_links test runs it).
"""

import re
import sys
import unicodedata
from pathlib import Path
from urllib.parse import unquote

FENCE = re.compile(r"^ {0,3}(`{3,}|~{3,})(.*)$")
ATX = re.compile(r"^ {0,3}(#{1,6})(?:[ \t]+(.*?))?[ \t]*$")
SETEXT = re.compile(r"^ {0,3}(=+|-+)[ \t]*$")
CODE_SPAN = re.compile(r"(`+)(.+?)\1", re.S)
INLINE_LINK = re.compile(r"!?\[((?:[^\[\]]|\[[^\[\]]*\])*)\]\(\s*(<[^>]*>|[^()\s]*(?:\([^()\s]*\)[^()\s]*)*)(?:\s+(?:\"[^\"]*\"|'[^']*'|\([^)]*\)))?\s*\)")
REFERENCE_DEFINITION = re.compile(r"^ {0,3}\[([^\]]+)\]:\s*(<[^>]*>|\S+)")
SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")


def lines_outside_fences(text):
    """(line number, line) for every line that is not inside a fenced code block, nor a fence."""
    fence = None
    for number, line in enumerate(text.splitlines(), start=1):
        match = FENCE.match(line)
        if fence is None:
            if match and not (match.group(1)[0] == "`" and "`" in match.group(2)):
                fence = match.group(1)
                continue
            yield number, line
        elif match and match.group(1)[0] == fence[0] and len(match.group(1)) >= len(fence) \
                and not match.group(2).strip():
            fence = None


def heading_text(raw):
    """The text GitHub makes an anchor of: the heading without its closing #s, links and markup."""
    text = re.sub(r"[ \t]+#+$", "", raw.strip())
    if re.fullmatch(r"#+", text):
        text = ""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", text)  # a link counts by its text
    text = re.sub(r"<[^>]+>", "", text)                      # inline HTML
    return text


def anchor_of(text):
    """GitHub's anchor of a heading's text (before the -1, -2 of repeated headings)."""
    text = text.strip().lower()
    kept = []
    for character in text:
        category = unicodedata.category(character)
        if character in " -_" or category[0] in "LN":
            kept.append(character)
    return "".join(kept).replace(" ", "-")


def anchors(path, cache={}):
    """Every heading anchor of a markdown file, repeated ones with their suffixes."""
    if path not in cache:
        seen = {}
        found = set()
        previous = None  # the line before, when it could be a setext heading's text
        for _, line in lines_outside_fences(path.read_text(encoding="utf-8")):
            text = None
            match = ATX.match(line)
            if match:
                text = heading_text(match.group(2) or "")
                previous = None
            elif previous is not None and SETEXT.match(line):
                text = heading_text(previous)
                previous = None
            else:
                stripped = line.strip()
                previous = line if stripped and not stripped.startswith(("|", ">", "-", "*", "+")) \
                    and not re.match(r"^\d+[.)]\s", stripped) and not line.startswith("    ") else None
            if text is None:
                continue
            base = anchor_of(text)
            count = seen.get(base, 0)
            seen[base] = count + 1
            found.add(base if count == 0 else f"{base}-{count}")
        cache[path] = found
    return cache[path]


def links(path):
    """(line number, text, target) of every link of a markdown file outside code."""
    for number, line in lines_outside_fences(path.read_text(encoding="utf-8")):
        definition = REFERENCE_DEFINITION.match(line)
        if definition:
            yield number, definition.group(1), definition.group(2)
            continue
        without_code = CODE_SPAN.sub(lambda m: " " * len(m.group(0)), line)
        for match in INLINE_LINK.finditer(without_code):
            yield number, match.group(1), match.group(2)


def check_link(source, target):
    """None when `target`, linked from the file `source`, resolves; else why not."""
    if target.startswith("<") and target.endswith(">"):
        target = target[1:-1]
    if not target or SCHEME.match(target) or target.startswith("//"):
        return None
    path_part, _, anchor = target.partition("#")
    path_part = unquote(path_part)
    destination = source if not path_part else (source.parent / path_part)
    if path_part.startswith("/"):
        return f"{path_part} is an absolute path (a link in the repository is relative)"
    if not destination.exists():
        return f"{path_part} does not exist (relative to {source.parent})"
    if not anchor:
        return None
    anchor = unquote(anchor)
    if destination.is_dir() or destination.suffix.lower() not in (".md", ".markdown"):
        return f"#{anchor}: {path_part} is not a markdown file, it has no headings"
    if anchor not in anchors(destination.resolve()):
        return f"#{anchor} is not the anchor of a heading of {destination.name}"
    return None


def main(argv):
    root = Path(argv[1] if len(argv) > 1 else ".")
    files = [root / "README.md"] + sorted((root / "docs").glob("*.md"))
    files = [f for f in files if f.is_file()]
    if not files:
        print(f"{root}: no README.md and no docs/*.md", file=sys.stderr)
        return 1
    failures = 0
    checked = 0
    for source in files:
        for number, text, target in links(source):
            checked += 1
            problem = check_link(source, target)
            if problem:
                failures += 1
                print(f"{source}:{number}: broken link [{text}]({target}): {problem}")
    if failures:
        sys.stdout.flush()
        print(f"{failures} broken link(s) of {checked} in {len(files)} files", file=sys.stderr)
        return 1
    print(f"{checked} links in {len(files)} files, all resolve")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
