"""Shared numpydoc text: a parameter described once, used by every function that takes it.

A docstring names a shared block by a line holding only ``%(name)s``; the
:class:`Shared` decorator puts the block there, indented as that line; a block
may name other blocks the same way (the idea of scipy's ``doccer`` and
matplotlib's ``_docstring.interpd``). ``inspect.getdoc``, ``help`` and the
documentation then read the full text.
"""

from __future__ import annotations

import re
import textwrap
from collections.abc import Callable
from typing import TypeVar

F = TypeVar("F", bound=Callable)

_PLACEHOLDER = re.compile(r"^([ \t]*)%\((\w+)\)s[ \t]*$", re.M)


class Shared:
    """Blocks of docstring text by name; calling it on a function fills its placeholders.

    Parameters
    ----------
    **blocks : str
        Name -> text (dedented; several lines keep their relative indentation).
    """

    def __init__(self, **blocks: str):
        self.blocks = {k: textwrap.dedent(v).strip("\n") for k, v in blocks.items()}

    def with_blocks(self, **more: str) -> Shared:
        """These blocks and ``more`` (a module adding its own to another's)."""
        return Shared(**self.blocks, **more)

    def fill(self, doc: str) -> str:
        """``doc`` with each placeholder line replaced by its block, indented as the line was."""

        def block(m: re.Match[str]) -> str:
            indent, name = m.group(1), m.group(2)
            if name not in self.blocks:
                raise KeyError(f"docstring placeholder %({name})s has no shared block")
            return textwrap.indent(self.blocks[name], indent)

        # a block may name other blocks: fill until none is left (blocks do not name themselves)
        for _ in range(len(self.blocks) + 1):
            filled = _PLACEHOLDER.sub(block, doc)
            if filled == doc:
                return filled
            doc = filled
        raise ValueError("docstring blocks name each other in a cycle")

    def __call__(self, f: F) -> F:
        if f.__doc__:
            f.__doc__ = self.fill(f.__doc__)
        return f

    def using(self, **fields: str) -> Callable[[F], F]:
        """A decorator that fills the placeholders, then writes ``fields`` into
        the text's ``{name}`` marks (only those names: other braces stay)."""

        def apply(f: F) -> F:
            if f.__doc__:
                doc = self.fill(f.__doc__)
                for k, v in fields.items():
                    doc = doc.replace("{" + k + "}", v)
                f.__doc__ = doc
            return f

        return apply
