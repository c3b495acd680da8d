"""MkDocs hook (``mkdocs.yml``: ``hooks``): read the pages' lists as GitHub does.

The pages are the README's Markdown, written for GitHub, where a list may
start right after a paragraph line and nests by two spaces. Python-Markdown,
which MkDocs uses, wants a blank line before a list (and before a table) and
four spaces per nesting level; otherwise a list renders as one paragraph and
nested items as siblings. This hook adds those blank lines and doubles the
indentation of list items and their continuation lines, outside code
fences, when a page is built. The files themselves stay as GitHub reads them.
"""
from __future__ import annotations

import re

_ITEM = re.compile(r"^( *)(?:[-*+]|\d+\.) ")
_FENCE = re.compile(r"^ *(```|~~~)")


def github_lists(markdown: str) -> str:
    """``markdown`` with GitHub-style lists and tables made Python-Markdown's."""
    out: list[str] = []
    in_fence = in_list = False
    prev = ""
    for line in markdown.split("\n"):
        if _FENCE.match(line):
            in_fence = not in_fence
            if in_list and line.startswith(" "):
                line = " " * (2 * (len(line) - len(line.lstrip()))) + line.lstrip()
        elif in_fence:
            pass
        elif (item := _ITEM.match(line)) is not None:
            indent = len(item.group(1))
            if not in_list and prev.strip():
                out.append("")
            line = " " * (2 * indent) + line[indent:]
            in_list = True
        elif not line.strip():
            pass
        elif in_list and line.startswith(" "):
            line = " " * (2 * (len(line) - len(line.lstrip()))) + line.lstrip()
        else:
            in_list = False
            if line.startswith("|") and prev.strip() and not prev.lstrip().startswith("|"):
                out.append("")
        out.append(line)
        prev = line
    return "\n".join(out)


def on_page_markdown(markdown: str, **kwargs) -> str:
    return github_lists(markdown)
