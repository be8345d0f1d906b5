"""Every public callable of `oga_rs` has a numpydoc docstring (as python-control's docstrings_test.py checks).

A public module is a module of the package whose dotted name has no part
starting with an underscore; it lists its API in ``__all__``. Every function
in ``__all__`` has a ``Parameters`` section naming each of its parameters
(when it has any) and a ``Returns`` section (unless it returns ``None``);
every class has a ``Parameters`` or ``Attributes`` section (exceptions: a
docstring). Units are written in the descriptions (reviewed by hand, not
parsed).
"""

import importlib
import inspect
import pkgutil
import re

import pytest

import oga_rs

#: Reader modules behind `oga_rs.io`, whose `__all__` exports their public functions (checked there).
BEHIND_A_PACKAGE = {"oga_rs.io.apt", "oga_rs.io.gcode", "oga_rs.io.tabular"}

PUBLIC_MODULES = sorted(
    m.name
    for m in pkgutil.walk_packages(oga_rs.__path__, "oga_rs.")
    if not any(part.startswith("_") for part in m.name.split(".")) and m.name not in BEHIND_A_PACKAGE
) + ["oga_rs"]


def _section(doc: str, title: str) -> str | None:
    """The body of a numpydoc section (``title`` underlined by dashes), or None."""
    m = re.search(rf"^{title}\n-{{{len(title)},}}\n(.*?)(?=^\S[^\n]*\n-{{3,}}\n|\Z)", doc, re.M | re.S)
    return None if m is None else m.group(1)


def _documented_names(section: str) -> set[str]:
    names = set()
    for line in section.splitlines():
        if line and not line[0].isspace():
            head = line.split(" : ")[0]
            names.update(n.strip().lstrip("*") for n in head.split(","))
    return names


def _callables():
    for modname in PUBLIC_MODULES:
        mod = importlib.import_module(modname)
        for name in getattr(mod, "__all__", ()):
            obj = getattr(mod, name)
            if getattr(obj, "__module__", "") == "oga_rs._core":
                continue  # the extension's API is declared in _core.pyi and checked by stubtest (make lint)
            if inspect.isfunction(obj) or inspect.isclass(obj):
                yield pytest.param(obj, id=f"{modname}.{name}")


@pytest.mark.parametrize("modname", PUBLIC_MODULES)
def test_public_module_lists_its_api(modname):
    mod = importlib.import_module(modname)
    assert isinstance(getattr(mod, "__all__", None), list), f"{modname} has no __all__"
    assert mod.__doc__ and mod.__doc__.strip(), f"{modname} has no module docstring"


@pytest.mark.parametrize("obj", list(_callables()))
def test_numpydoc_sections(obj):
    doc = inspect.getdoc(obj) or ""
    assert doc.strip(), "no docstring"
    if inspect.isclass(obj):
        if issubclass(obj, BaseException):
            return
        assert _section(doc, "Parameters") is not None or _section(doc, "Attributes") is not None, (
            "class docstring without a Parameters or Attributes section"
        )
        return
    sig = inspect.signature(obj)
    params = [p for p in sig.parameters.values() if p.name not in ("self", "cls")]
    if params:
        section = _section(doc, "Parameters")
        assert section is not None, "no Parameters section"
        missing = [p.name for p in params if p.name not in _documented_names(section)]
        assert not missing, f"parameters not documented: {missing}"
    if sig.return_annotation not in (None, "None"):
        assert _section(doc, "Returns") is not None or _section(doc, "Yields") is not None, "no Returns section"


def test_the_checker_sees_a_missing_parameter():
    """The section parser itself: a parameter left out is found."""

    def f(a, b):
        """Sum.

        Parameters
        ----------
        a : float
            First, mm.

        Returns
        -------
        float
            The sum, mm.
        """

    section = _section(inspect.getdoc(f), "Parameters")
    assert section is not None and _documented_names(section) == {"a"}
    assert _section(inspect.getdoc(f), "Returns") is not None


@pytest.mark.parametrize("obj", list(_callables()))
def test_shared_text_is_filled_in(obj):
    """Docstrings that take shared parameter text (`oga_rs._docstrings.Shared`) read it in full:
    no ``%(name)s`` placeholder or ``{field}`` mark of a template is left."""
    doc = inspect.getdoc(obj) or ""
    assert "%(" not in doc
    assert not re.search(r"\{(path|also|listing|suffix|file|input)\}", doc)


def test_shared_blocks_indent_as_their_placeholder():
    """A block lands at its placeholder's indentation, nested blocks too; an unknown name is refused."""
    from oga_rs._docstrings import Shared

    docs = Shared(
        x="""
        x : float
            Length, mm.
    """,
        xy="""
        %(x)s
        y : float
            Width, {unit}.
    """,
    )

    @docs.using(unit="mm")
    def f(x, y):
        """Area.

        Parameters
        ----------
        %(xy)s
        """

    section = _section(inspect.getdoc(f), "Parameters")
    assert section == "x : float\n    Length, mm.\ny : float\n    Width, mm."
    with pytest.raises(KeyError, match="nope"):
        docs.fill("    %(nope)s\n")
