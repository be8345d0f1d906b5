"""Data shipped inside the package: machine descriptions, part programs, job files, demo setpoints.

The files live in the package (``oga_rs/bundled/``) and are read with
:mod:`importlib.resources`, so they are there in an installed wheel as well as
in a source checkout (where ``bundled/`` links to ``fixtures/``). Listings are
globs over the shipped folders: a file added to ``fixtures/machines`` or
``fixtures/parts`` is listed without a code change.

>>> from oga_rs import data
>>> data.parts()                       # doctest: +SKIP
['freeform_5axis', 'thesis_like_yz_3axis', 'thesis_like_yza']
>>> oga_rs.read_toolpath(data.part_path("thesis_like_yza"))   # doctest: +SKIP
"""

from __future__ import annotations

import atexit
import contextlib
import os
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path

from ._docstrings import Shared

__all__ = [
    "jobs",
    "job_path",
    "machines",
    "machine_path",
    "part_path",
    "parts",
    "resolve_machine",
    "resolve_part",
    "setpoints",
    "setpoints_path",
]

#: Docstring text shared by the listings and look-ups below (``%(listing)s`` etc.).
_DOCS = Shared(
    listing="""
        Returns
        -------
        list of str
            Names accepted by :func:`{path}`{also}.
    """,
    bundled_path="""
        Parameters
        ----------
        name : str
            A name from :func:`{listing}` (``"{suffix}"`` may be given).

        Returns
        -------
        pathlib.Path
            The {file}.

        %(not_bundled)s
    """,
    not_bundled="""
        Raises
        ------
        FileNotFoundError
            ``name`` is not bundled; the message lists the bundled names.
    """,
)

#: Suffix of a part's contact-point (CC) companion file next to its CL file.
_CC_SUFFIX = "_cc.csv"
#: Kept open for the life of the process: paths extracted from a zipped install stay readable.
_EXTRACTED = contextlib.ExitStack()
atexit.register(_EXTRACTED.close)


def _folder(kind: str) -> Traversable:
    return resources.files("oga_rs").joinpath("bundled", kind)


def _names(kind: str, suffix: str) -> list[str]:
    folder = _folder(kind)
    if not folder.is_dir():
        return []
    return sorted(f.name[: -len(suffix)] for f in folder.iterdir() if f.is_file() and f.name.endswith(suffix))


def _path(kind: str, name: str, suffix: str, listing: list[str]) -> Path:
    stem = name[: -len(suffix)] if name.endswith(suffix) else name
    if stem not in listing:
        available = ", ".join(listing) or "none"
        raise FileNotFoundError(f"no bundled {kind[:-1]} named {name!r} (bundled: {available})")
    res = _folder(kind).joinpath(stem + suffix)
    if isinstance(res, Path):
        return res
    # A zip or other non-file install: extract once, kept until the process exits.
    return _EXTRACTED.enter_context(resources.as_file(res))


@_DOCS.using(path="part_path", also=", ``oga demo --part`` and ``oga plan``")
def parts() -> list[str]:
    """Names of the bundled part programs (APT/CL files), sorted.

    %(listing)s
    """
    return _names("parts", ".cl")


@_DOCS
def part_path(name: str, kind: str = "cl") -> Path:
    """Path of a bundled part program, valid for reading.

    Parameters
    ----------
    name : str
        A name from :func:`parts` (``".cl"`` may be given).
    kind : {"cl", "cc"}
        ``"cl"``: the APT/CL tool path (tool centre C_L and axis, mm);
        ``"cc"``: its CSV of contact points C_C (mm) and surface normals.

    Returns
    -------
    pathlib.Path
        The file (extracted to a temporary file for a zipped install).

    %(not_bundled)s
    """
    if kind not in ("cl", "cc"):
        raise ValueError(f"kind must be 'cl' or 'cc', got {kind!r}")
    cl = _path("parts", name, ".cl", parts())
    if kind == "cl":
        return cl
    cc = cl.with_name(cl.stem + _CC_SUFFIX)
    if not cc.is_file():
        raise FileNotFoundError(f"bundled part {cl.stem!r} has no contact-point file {cc.name}")
    return cc


@_DOCS.using(path="machine_path", also=" and ``--machine``")
def machines() -> list[str]:
    """Names of the bundled machine descriptions (TOML), sorted.

    %(listing)s
    """
    return _names("machines", ".toml")


@_DOCS.using(listing="machines", suffix=".toml", file="machine file")
def machine_path(name: str) -> Path:
    """Path of a bundled machine TOML (for :meth:`oga_rs.Machine.from_toml`).

    %(bundled_path)s
    """
    return _path("machines", name, ".toml", machines())


@_DOCS.using(path="job_path", also=" and ``oga run NAME``")
def jobs() -> list[str]:
    """Names of the bundled example job files (``oga run``), sorted.

    %(listing)s
    """
    return _names("jobs", ".toml")


@_DOCS.using(listing="jobs", suffix=".toml", file="job file")
def job_path(name: str) -> Path:
    """Path of a bundled example job file; its relative ``part`` paths point at the bundled parts.

    %(bundled_path)s
    """
    return _path("jobs", name, ".toml", jobs())


@_DOCS.using(path="setpoints_path", also="")
def setpoints() -> list[str]:
    """Names of the bundled setpoint tables (Parquet: ``t`` in s, axes in mm / deg).

    %(listing)s
    """
    return _names("setpoints", ".parquet")


@_DOCS
def setpoints_path(name: str = "demo_yza") -> Path:
    """Path of a bundled setpoint table.

    Parameters
    ----------
    name : str
        A name from :func:`setpoints` (default: the demo's smooth Y-Z-A
        motion at T_e = 6 ms).

    Returns
    -------
    pathlib.Path
        The Parquet file.

    %(not_bundled)s
    """
    return _path("setpoints", name, ".parquet", setpoints())


def _resolve(spec: str | os.PathLike[str], kind: str, suffix: str, names: list[str], lookup) -> Path:
    p = Path(spec).expanduser()
    if p.exists():
        return p
    text = str(spec)
    stem = text[: -len(suffix)] if text.endswith(suffix) else text
    if stem in names:
        return lookup(stem)
    available = ", ".join(names) or "none"
    raise FileNotFoundError(f"{kind} not found: {spec} (neither a file nor a bundled name; bundled: {available})")


def resolve_part(spec: str | os.PathLike[str]) -> Path:
    """An existing part-program file, or the bundled part of that name.

    Parameters
    ----------
    spec : str or path-like
        A path (used when the file exists) or a name from :func:`parts`.

    Returns
    -------
    pathlib.Path
        The part-program file.

    Raises
    ------
    FileNotFoundError
        Neither; the message names ``spec`` and lists the bundled parts.
    """
    return _resolve(spec, "part program", ".cl", parts(), part_path)


def resolve_machine(spec: str | os.PathLike[str]) -> Path:
    """An existing machine TOML file, or the bundled machine of that name.

    Parameters
    ----------
    spec : str or path-like
        A path (used when the file exists) or a name from :func:`machines`.

    Returns
    -------
    pathlib.Path
        The machine file.

    Raises
    ------
    FileNotFoundError
        Neither; the message names ``spec`` and lists the bundled machines.
    """
    return _resolve(spec, "machine file", ".toml", machines(), machine_path)
