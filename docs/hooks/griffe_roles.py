"""Griffe extension: the docstrings' Sphinx roles become links in the API reference.

The package's docstrings cross-reference with roles (``:class:`~dualarm.control.Record```,
``:func:`simulate```). Markdown has no roles, so without this the page would show
``:class:`` literally. Each role becomes an *optional* cross-reference of mkdocs-autorefs:
a link when the target is documented, plain code otherwise (a role may name a private
helper or an outside library, which is not an error in a docstring). ``~`` shows the last
part of the name only, as in Sphinx. A name without a module is taken as one of the
object's class (``:meth:``, ``:attr:``) or of its module (the other roles).
"""

from __future__ import annotations

import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:py:)?(mod|class|func|meth|data|attr|exc|obj|const):`(~?)([\w.]+?)(\(\))?`")


def _identifier(role: str, name: str, obj: Any) -> str:
    """The full name a role points to.

    As written if it starts at ``dualarm``; a method or attribute (``:meth:``, ``:attr:``) of
    the object's class; else a name of the object's module.
    """
    if name.startswith("dualarm"):
        return name
    if role in ("meth", "attr"):
        owner = obj if getattr(obj, "is_class", False) else getattr(obj, "parent", None)
        if owner is not None and getattr(owner, "is_class", False):
            return f"{owner.path}.{name}"
    module = obj.module.path if hasattr(obj, "module") else obj.path
    return f"{module}.{name}"


def convert(text: str, obj: Any) -> str:
    """``text`` with each role replaced by an optional cross-reference."""

    def link(m: re.Match[str]) -> str:
        role, short, name, call = m.group(1), m.group(2), m.group(3), m.group(4) or ""
        shown = (name.rsplit(".", 1)[-1] if short else name) + call
        return (f'<autoref identifier="{_identifier(role, name, obj)}" optional>'
                f"<code>{shown}</code></autoref>")

    return ROLE.sub(link, text)


class SphinxRoles(griffe.Extension):
    """Turn Sphinx roles in every docstring into optional autorefs."""

    def on_instance(self, *, node: Any, obj: griffe.Object, agent: Any, **kwargs: Any) -> None:
        """Rewrite the docstring of each object as it is loaded."""
        if obj.docstring is not None:
            obj.docstring.value = convert(obj.docstring.value, obj)
