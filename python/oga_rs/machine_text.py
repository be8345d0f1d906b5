"""Editing a machine TOML text in place: values replaced, comments kept.

A value line ``key = value  # comment`` inside its table ``[a.b.c]`` gets the
new value and the new comment; a key missing from its table is added after
the table's header, a missing table is appended. The result is parsed back
and every replaced value compared, so an edit that did not land is an error,
not a silently unchanged file.
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Mapping

__all__ = ["replace_values"]


#: A TOML value the editor writes: a number, or an array of numbers (list or tuple).
Value = float | list[float] | tuple[float, ...]


def _literal(v: Value) -> str:
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_literal(x) for x in v) + "]"
    return repr(float(v))


def _depth(fragment: str) -> int:
    """Net count of open array brackets in a TOML value fragment (numbers only, comment dropped)."""
    code = fragment.split("#", 1)[0]
    return code.count("[") - code.count("]")


def _lookup(doc: dict, path: str):
    node = doc
    for part in path.split("."):
        node = node[part]
    return node


def replace_values(
    text: str,
    values: Mapping[str, Value],
    notes: Mapping[str, str] | None = None,
    header: str | None = None,
) -> str:
    """Replace dotted-path values in a machine TOML text.

    Parameters
    ----------
    text : str
        The TOML text.
    values : mapping of str to float or list/tuple of float
        Dotted path (``"axes.Y.velocity_pi.kp"``) -> new value (numbers in the
        file's units; lists and tuples are written as arrays). Written with ``repr``,
        so the file reads back to the same bits.
    notes : mapping of str to str, optional
        Dotted path -> comment written after the value (replacing the old one).
    header : str, optional
        Comment lines put on top of the text (``#`` added where missing).

    Returns
    -------
    str
        The edited text.

    Raises
    ------
    ValueError
        A value that does not read back from the edited text.
    """
    notes = dict(notes or {})
    lines = text.splitlines()
    for path, v in values.items():
        table, key = path.rsplit(".", 1)
        new = f"{key} = {_literal(v)}"
        if path in notes:
            new += f"  # {notes[path]}"
        head = re.compile(rf"^\s*\[\s*{re.escape(table)}\s*\]\s*(#.*)?$")
        start = next((i for i, ln in enumerate(lines) if head.match(ln)), None)
        if start is None:
            lines += ["", f"[{table}]", new]
            continue
        end = next((i for i in range(start + 1, len(lines)) if lines[i].lstrip().startswith("[")), len(lines))
        keyline = re.compile(rf"^\s*{re.escape(key)}\s*=")
        hit = next((i for i in range(start + 1, end) if keyline.match(lines[i])), None)
        if hit is None:
            lines.insert(start + 1, new)
        else:
            # A multi-line array value: drop its continuation lines with it.
            last = hit
            depth = _depth(lines[hit].split("=", 1)[1])
            while depth > 0 and last + 1 < len(lines):
                last += 1
                depth += _depth(lines[last])
            lines[hit : last + 1] = [new]
    if header:
        top = [ln if ln.startswith("#") else f"# {ln}" for ln in header.splitlines()]
        lines = top + lines
    out = "\n".join(lines) + "\n"
    doc = tomllib.loads(out)
    for path, v in values.items():
        try:
            got = _lookup(doc, path)
        except KeyError:
            raise ValueError(f"machine text: `{path}` did not land in the edited text") from None
        want = [float(x) for x in v] if isinstance(v, (list, tuple)) else float(v)
        if got != want:
            raise ValueError(f"machine text: `{path}` reads back as {got!r}, not {want!r}")
    return out
