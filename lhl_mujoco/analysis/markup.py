"""User text in Markdown: names, labels, paths and reasons written into report.md as text, never
as markup (a link, an image, emphasis, raw HTML, a table cell), so that nothing a user typed
becomes live in report.html (issue 20)."""
from __future__ import annotations

import re

__all__ = ["md_text", "md_code", "md_code_block"]


_MD_SPECIAL = re.compile(r"([\\`*_\[\]<>!|&#])")


def md_text(text) -> str:
    """User text (a name, a label, a path, a reason) as literal Markdown: every character that
    could start markup (a link, an image, emphasis, raw HTML, a table cell) is escaped, and
    line breaks become spaces, so ``[x](javascript:...)`` stays text in report.html.

    Parameters
    ----------
    text : object
        The text (anything with a ``str``).

    Returns
    -------
    str
    """
    out = " ".join(str(text).splitlines())
    return _MD_SPECIAL.sub(lambda m: "&amp;" if m.group(1) == "&" else ("&lt;" if m.group(1) == "<" else "\\" + m.group(1)), out)


def md_code(text) -> str:
    """User text as an inline code span, fenced by more backticks than it holds (so a backtick in
    a name cannot end the span early); line breaks become spaces (a ``|`` inside a code span does
    not split a table cell).

    Parameters
    ----------
    text : object
        The text (anything with a ``str``).

    Returns
    -------
    str
    """
    t = " ".join(str(text).splitlines())
    fence = "`" * (max((len(r) for r in re.findall("`+", t)), default=0) + 1)
    pad = " " if t.startswith("`") or t.endswith("`") or fence != "`" else ""
    return f"{fence}{pad}{t}{pad}{fence}"


def md_code_block(text) -> list[str]:
    """An indented code block of ``text``: every line indented, so a newline inside (a quoted
    path) stays inside the block.

    Parameters
    ----------
    text : object
        The text (anything with a ``str``).

    Returns
    -------
    list of str
        The block's lines.
    """
    return [f"    {ln}" for ln in str(text).split("\n")]

