"""A griffe extension for the API reference (``mkdocs.yml``: ``extensions``).

The project's docstrings are Google style with Sphinx-like inline roles
(``:func:`load_road```, ``:class:`Road```), reST ``.. code-block::``
directives and ``::`` literal-block markers. mkdocstrings renders docstrings
as Markdown, where these would show as raw text. This extension rewrites
them, in the loaded docstrings only (the source is untouched):

* ``:role:`target``` and ``:role:`~target``` -> ```target``` (inline code);
* a ``.. code-block:: LANG`` line -> dropped (the indented block after it is
  a Markdown code block already);
* a paragraph ending in ``::`` -> ending in ``:``, its indented block a code
  block as in reST;
* a bracketed group followed by another one or by a parenthesis, as in
  ``over [0, length_m] [rad]`` (an interval, then a unit), gets its brackets
  escaped, so Markdown does not read it as a reference link (outside inline
  code only).
"""
from __future__ import annotations

import re

from griffe import Extension, Object

_ROLE = re.compile(r":(?:py:)?(?:func|class|meth|mod|data|attr|exc|obj|const|ref|term):`~?([^`]+)`")
_DIRECTIVE = re.compile(r"^\s*\.\. (?:code-block|code|sourcecode)::.*$", re.MULTILINE)
_LITERAL = re.compile(r"(\S)::[ \t]*$", re.MULTILINE)
_LINKLIKE = re.compile(r"\[([^\[\]`\n]*)\](\s?)(?=[\[(])")
_CODE_SPAN = re.compile(r"(`+)(?:.|\n)*?\1")


def _escape_brackets(text: str) -> str:
    out, last = [], 0
    for m in _CODE_SPAN.finditer(text):
        out.append(_LINKLIKE.sub(r"\\[\1\\]\2", text[last:m.start()]))
        out.append(m.group(0))
        last = m.end()
    out.append(_LINKLIKE.sub(r"\\[\1\\]\2", text[last:]))
    return "".join(out)


def rewrite(text: str) -> str:
    """The docstring ``text`` with its reST roles and markers made Markdown."""
    text = _ROLE.sub(lambda m: f"`{m.group(1)}`", text)
    text = _DIRECTIVE.sub("", text)
    return _escape_brackets(_LITERAL.sub(r"\1:", text))


class RstRoles(Extension):
    """Rewrite reST roles and literal-block markers in every docstring."""

    def on_instance(self, *, obj: Object, **kwargs) -> None:
        if obj.docstring is not None:
            obj.docstring.value = rewrite(obj.docstring.value)
