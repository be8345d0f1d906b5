"""CSV and Parquet toolpaths.

Required columns ``x, y, z`` (C_L, mm) and ``i, j, k`` (tool axis); optional
``feed`` (m/min, empty = not programmed), ``motion`` ("feed" | "rapid";
absent: every row "feed") and ``operation`` (text, empty = none). Every other column (for instance the
CC data ``cc_x, cc_y, cc_z, n_x, n_y, n_z``) is kept as it is. ``block`` and
``line`` of the input are replaced: ``block`` is renumbered 0.., ``line`` is
the 1-based line of the CSV file (header = line 1; blank lines count and are
skipped; quoted fields spanning lines are not supported) or the 1-based row
of the Parquet file.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import polars as pl

from ._common import REVERSAL_ANGLE_DEG, TOOLPATH_COLUMNS, ToolpathError, check_extent, finish

REQUIRED = ("x", "y", "z", "i", "j", "k")


def _numeric(df: pl.DataFrame, col: str, line_of: np.ndarray, path, *, required: bool) -> np.ndarray:
    s = df[col]
    if s.dtype == pl.String:
        stripped = s.str.strip_chars()
        v = stripped.cast(pl.Float64, strict=False)
        bad = v.is_null() & stripped.is_not_null() & (stripped != "")
        if bad.any():
            r = int(np.argmax(bad.to_numpy()))
            raise ToolpathError(f"malformed number {s[r]!r} in column {col!r}", path, int(line_of[r]))
    else:
        try:
            v = s.cast(pl.Float64)
        except Exception as e:  # a non-numeric Parquet column
            raise ToolpathError(f"column {col!r} is not numeric ({s.dtype})", path, None) from e
    if required and (v.is_null().any() or v.is_nan().any()):
        r = int(np.argmax((v.is_null() | v.is_nan()).to_numpy()))
        raise ToolpathError(f"missing field: no value in column {col!r}", path, int(line_of[r]))
    return v.to_numpy().astype(np.float64)  # nulls → NaN


def _from_frame(df: pl.DataFrame, line_of: np.ndarray, path, reversal_angle, travel=None) -> pl.DataFrame:
    missing = [c for c in REQUIRED if c not in df.columns]
    if missing:
        raise ToolpathError(f"missing column(s) {', '.join(missing)}; need x, y, z, i, j, k", path, None)
    xyz = np.column_stack([_numeric(df, c, line_of, path, required=True) for c in "xyz"])
    ijk = np.column_stack([_numeric(df, c, line_of, path, required=True) for c in "ijk"])
    feed = _numeric(df, "feed", line_of, path, required=False) if "feed" in df.columns else np.full(len(df), np.nan)
    rapid = None
    if "motion" in df.columns:
        m = df["motion"].cast(pl.Utf8).str.strip_chars().str.to_lowercase()
        bad = ~m.is_in(["feed", "rapid"]).fill_null(False)
        if bad.any():
            r = int(np.argmax(bad.to_numpy()))
            raise ToolpathError(f"motion must be 'feed' or 'rapid', got {df['motion'][r]!r}", path, int(line_of[r]))
        rapid = (m == "rapid").to_numpy()
    ops = None
    if "operation" in df.columns:
        ops = [None if (o is None or o == "") else o for o in df["operation"].cast(pl.Utf8).to_list()]
    extra = df.select([c for c in df.columns if c not in TOOLPATH_COLUMNS])
    check_extent(path, xyz, line_of, False, travel)
    return finish(path, line_of, xyz, ijk, feed, rapid, extra, reversal_angle=reversal_angle, operation=ops)


def read_csv(
    path: str | os.PathLike[str], *, reversal_angle: float | None = REVERSAL_ANGLE_DEG, travel=None
) -> pl.DataFrame:
    try:
        header = pl.read_csv(os.fspath(path), n_rows=0).columns
        overrides = {c: pl.String for c in (*REQUIRED, "feed", "motion", "operation") if c in header}
        df = pl.read_csv(os.fspath(path), schema_overrides=overrides, infer_schema_length=None)
    except pl.exceptions.PolarsError as e:
        raise ToolpathError(f"cannot read CSV: {e}", path, None) from e
    line_of = np.arange(len(df), dtype=np.int64) + 2
    blank = np.asarray(df.select(pl.all_horizontal(pl.all().is_null())).to_series().to_numpy(), dtype=bool)
    if blank.any():
        df = df.filter(pl.Series(~blank))
        line_of = line_of[~blank]
    if len(df) == 0:
        raise ToolpathError("no data rows", path, None)
    return _from_frame(df, line_of, path, reversal_angle, travel)


def read_parquet(
    path: str | os.PathLike[str], *, reversal_angle: float | None = REVERSAL_ANGLE_DEG, travel=None
) -> pl.DataFrame:
    try:
        df = pl.read_parquet(os.fspath(path))
    except pl.exceptions.PolarsError as e:
        raise ToolpathError(f"cannot read Parquet: {e}", path, None) from e
    if len(df) == 0:
        raise ToolpathError("no data rows", path, None)
    return _from_frame(df, np.arange(len(df), dtype=np.int64) + 1, path, reversal_angle, travel)


def _for_table(df: pl.DataFrame) -> pl.DataFrame:
    cols = ["block", *REQUIRED, "feed"]
    out = df.drop([c for c in ("line",) if c in df.columns])
    if "block" not in out.columns:
        out = out.with_row_index("block").with_columns(pl.col("block").cast(pl.Int64))
    if "feed" not in out.columns:
        out = out.with_columns(pl.lit(None, dtype=pl.Float64).alias("feed"))
    cols += [c for c in ("motion", "operation") if c in out.columns]
    return out.select(cols + [c for c in out.columns if c not in cols])


def write_csv(df: pl.DataFrame, path: Path) -> None:
    _for_table(df).write_csv(path)


def write_parquet(df: pl.DataFrame, path: Path) -> None:
    _for_table(df).write_parquet(path)
