"""MkDocs hook: LaTeX math in the pages becomes MathML at build time (no script, no fetch).

``$$ ... $$`` (display) and ``$ ... $`` (inline) outside code are converted with
``latex2mathml``; browsers draw MathML natively, so the site needs no JavaScript math
renderer and nothing from the network. A formula the converter cannot read fails the build
(a page that shows raw LaTeX is a broken page).
"""

from __future__ import annotations

import re
from typing import Any

#: fenced code blocks and inline code spans, which keep their dollars
_CODE = re.compile(r"(^```.*?^```[ \t]*$|^~~~.*?^~~~[ \t]*$|`[^`\n]+`)", re.S | re.M)
_DISPLAY = re.compile(r"\$\$(.+?)\$\$", re.S)
_INLINE = re.compile(r"(?<![\\$\w])\$(?!\s)([^$\n]+?)(?<!\s)\$(?![\w$])")


def convert(latex: str, display: bool) -> str:
    """MathML of ``latex``; raises ``ValueError`` naming the formula if it cannot be read."""
    from latex2mathml.converter import convert as to_mathml

    try:
        return to_mathml(latex.strip(), display="block" if display else "inline")
    except Exception as exc:  # noqa: BLE001 - report which formula failed
        raise ValueError(f"cannot convert the formula {latex.strip()!r}: {exc}") from exc


def render_math(markdown: str) -> tuple[str, dict[str, str]]:
    """``markdown`` with each formula outside code replaced by a token, and the tokens' MathML.

    The MathML goes in after Markdown has run (:func:`restore`), so that nothing in a
    formula is read as Markdown (``*``, ``_``).
    """
    found: dict[str, str] = {}

    def token(mathml: str, display: bool) -> str:
        key = f"DUALARMMATH{len(found):05d}X"
        found[key] = mathml
        return f"\n\n{key}\n\n" if display else key

    parts = _CODE.split(markdown)
    for i in range(0, len(parts), 2):  # even parts are outside code
        text = _DISPLAY.sub(lambda m: token(convert(m.group(1), True), True), parts[i])
        parts[i] = _INLINE.sub(lambda m: token(convert(m.group(1), False), False), text)
    return "".join(parts), found


def restore(html: str, found: dict[str, str]) -> str:
    """Put the MathML of :func:`render_math` in place of its tokens."""
    for key, mathml in found.items():
        html = html.replace(f"<p>{key}</p>", mathml).replace(key, mathml)
    return html


_PAGES: dict[str, dict[str, str]] = {}


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    """Replace the page's formulas by tokens (MkDocs hook)."""
    try:
        text, found = render_math(markdown)
    except ValueError as exc:
        raise ValueError(f"{page.file.src_uri}: {exc}") from exc
    _PAGES[page.file.src_uri] = found
    return text


def on_page_content(html: str, page: Any, config: Any, files: Any) -> str:
    """Put the page's MathML in (MkDocs hook)."""
    return restore(html, _PAGES.pop(page.file.src_uri, {}))
