"""Batch runs over part libraries (``oga batch``).

A *library* is a folder of part programs (``*.cl``, ``*.cls``, ``*.apt``,
``*.nc``, ``*.ngc``, ``*.gcode``, ``*.mpf``, ``*.csv``, ``*.parquet``; only the
top level is scanned), each optionally with an override file
``<stem>.job.toml`` whose keys replace the batch settings for that part.

One task per part: plan the setpoints, run the cases, save every
:class:`~oga_rs.search.SearchResult` under ``out_dir/<part>/<case>/``, and
write ``out_dir/<part>/done.json`` (the rows of that part, written atomically
after the part finished). All rows go to one table
``out_dir/batch_results.parquet`` (written to a temporary file, then
``os.replace``-d). A re-run skips parts whose marker matches the part file and
the settings (same SHA-256); parts that failed are retried.

Engines: ``"local"`` (a :class:`concurrent.futures.ProcessPoolExecutor`) and
``"dask"`` (one ``dask.distributed`` task per part, on a ``LocalCluster`` when no
scheduler address is given).

Settings: a job in the one job schema of :mod:`oga_rs.job` (a dict, or a TOML
job file), without ``part`` (the library gives the parts) and without
``outputs.directory``/``outputs.overwrite`` (``out_dir`` holds every part).
The batch's own defaults (:data:`DEFAULT_SETTINGS`) differ from ``oga run``'s
in three keys: cases ``["r0", "b2"]`` with ``cases.r0 = "initial"`` (r0 at
Table 3.2's gains, no grid search) and no report or gain-table export. Every
case runs through :func:`oga_rs.pipeline.run_job`; ``[config]`` holds the
:class:`~oga_rs.search.OgaConfig` fields of every case, e.g.
``{p0 = 3, horizon = 6}``.
"""

from __future__ import annotations

import concurrent.futures as cf
import copy
import hashlib
import json
import multiprocessing
import os
import tempfile
import time
import tomllib
import traceback
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import polars as pl

from .job import JobError, job_from_mapping
from .pipeline import BUNDLED_MACHINES, Job, run_job

__all__ = ["DEFAULT_SETTINGS", "PART_SUFFIXES", "find_parts", "load_settings", "run_batch", "validate_settings"]

PART_SUFFIXES = (
    ".cl", ".cls", ".clsf", ".apt", ".aptsource", ".ncl", ".nc", ".ngc", ".gcode",
    ".mpf", ".spf", ".iso", ".tap", ".csv", ".parquet", ".pq",
)  # fmt: skip
RESULTS_NAME = "batch_results.parquet"
MARKER_NAME = "done.json"

DEFAULT_SETTINGS: dict[str, Any] = {
    "machine": "mikron_ucp710",
    "feed": 3.0,
    "tool": {"kind": "ball", "r": 5.0},
    "tilt_deg": 5.0,
    "yaw_deg": 0.0,
    "cases": {"run": ["r0", "b2"], "r0": "initial"},
    "config": {},
    "outputs": {"report": False, "export": "none"},
}
#: Tables whose keys a part's override file replaces one by one (``tool`` as a whole when it names a new kind).
_MERGED_TABLES = ("tool", "config", "cases", "gains", "gpc", "constraints", "outputs")
#: Placeholder part while the settings are checked before any part is read.
_NO_PART = Path("<library part>")

SCHEMA = {
    "part": pl.String,
    "file": pl.String,
    "case": pl.String,
    "samples": pl.Int64,
    "mean_abs_um": pl.Float64,
    "max_abs_um": pl.Float64,
    "improvement": pl.Float64,
    "vs_initial": pl.Float64,
    "fallback": pl.Boolean,
    "time_s": pl.Float64,
    "status": pl.String,
    "error": pl.String,
    "result_path": pl.String,
}


# ----------------------------------------------------------------- settings


def _normalised(settings: Mapping[str, Any]) -> dict[str, Any]:
    s = copy.deepcopy(dict(settings))
    if isinstance(s.get("cases"), (list, tuple)):
        s["cases"] = {"run": list(s["cases"])}  # `cases = [...]` is short for `[cases] run = [...]`
    return s


def validate_settings(
    settings: Mapping[str, Any], base_dir: Path | None = None, source: str = "settings"
) -> dict[str, Any]:
    """Check batch settings (already merged with the defaults) against the job schema.

    Parameters
    ----------
    settings : mapping
        The settings in the job schema of :mod:`oga_rs.job`, without ``part``.
    base_dir : path, optional
        Folder a relative ``machine`` path is read from.
    source : str
        Name of the settings in error messages (a file name).

    Returns
    -------
    dict
        The settings with ``cases`` as a table and the machine path made
        absolute. Raises ``ValueError`` (a :class:`~oga_rs.job.JobError`)
        with one readable line naming the key.
    """
    s = _normalised(settings)
    outputs = s.get("outputs", {})
    if isinstance(outputs, Mapping):
        for k in ("directory", "overwrite"):
            if k in outputs:
                raise JobError(
                    f"{source}: `outputs.{k}` is set by the batch (its out_dir holds every part); remove the key"
                )
    machine = s.get("machine", BUNDLED_MACHINES[0])
    if isinstance(machine, str) and machine and machine.lower() not in BUNDLED_MACHINES:
        from . import data

        p = Path(machine).expanduser()
        if not p.is_absolute() and base_dir is not None:
            p = base_dir / p
        if p.is_file():
            s["machine"] = str(p.resolve())
        elif machine in data.machines():
            s["machine"] = str(data.machine_path(machine))
        else:
            raise JobError(f"{source}: `machine`: machine file not found: {p}")
    job_from_mapping(s, source, base_dir, part=_NO_PART)  # raises on any bad key or value
    return s


def merge_settings(base: Mapping[str, Any], override: Mapping[str, Any] | None) -> dict[str, Any]:
    """Settings with the keys of an override replaced.

    Parameters
    ----------
    base : mapping
        Settings in the job schema.
    override : mapping, optional
        Keys that replace ``base``'s; the tables of :data:`_MERGED_TABLES` are
        merged key by key (a ``tool`` naming a new ``kind`` replaces the whole
        table; a new ``cases.run`` drops the overrides of cases it no longer runs).

    Returns
    -------
    dict
        A new settings dict (``base`` is not modified).
    """
    out = _normalised(base)
    for k, v in _normalised(override or {}).items():
        if k in _MERGED_TABLES and isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            if k == "tool" and "kind" in v:
                out[k] = dict(v)  # a new tool kind replaces the whole table
            else:
                merged = {**out[k], **copy.deepcopy(dict(v))}
                if k == "cases" and "run" in v:
                    run = {str(c).strip().lower() for c in v["run"]} if isinstance(v["run"], list) else set()
                    merged = {c: o for c, o in merged.items() if c in ("run", "r0") or c in run or c in v}
                out[k] = merged
        else:
            out[k] = copy.deepcopy(v)
    return out


def load_settings(
    path: str | os.PathLike[str] | None = None, settings: Mapping[str, Any] | None = None
) -> dict[str, Any]:
    """Batch settings: the defaults, then the job file ``path``, then ``settings``.

    Parameters
    ----------
    path : path, optional
        TOML job file (the job schema without ``part``); a relative machine
        path in it is read from its folder.
    settings : mapping, optional
        Keys over both.

    Returns
    -------
    dict
        The validated settings (see :func:`validate_settings`).
    """
    merged = copy.deepcopy(DEFAULT_SETTINGS)
    base_dir = None
    if path is not None:
        p = Path(path)
        if not p.is_file():
            raise FileNotFoundError(f"job file not found: {p}")
        try:
            job = tomllib.loads(p.read_text())
        except tomllib.TOMLDecodeError as e:
            raise ValueError(f"{p}: malformed TOML: {e}") from None
        base_dir = p.parent
        merged = validate_settings(merge_settings(merged, job), base_dir, source=str(p))
    merged = merge_settings(merged, settings)
    return validate_settings(merged, base_dir or Path.cwd())


def _part_job(s: Mapping[str, Any], part: Path, part_dir: Path, source: str) -> Job:
    job = job_from_mapping(s, source, part.parent, part=part)
    job.output = part_dir
    job.overwrite = True  # a part's folder is the batch's: a re-run replaces what a failed run left
    return job


# ----------------------------------------------------------------- library


def find_parts(library_dir: str | os.PathLike[str]) -> list[tuple[str, Path]]:
    """The part programs of a library folder.

    Parameters
    ----------
    library_dir : path
        The folder (its top level only; see :data:`PART_SUFFIXES`).

    Returns
    -------
    list of (str, pathlib.Path)
        ``(part name, path)``, sorted by file name; the name is the file stem,
        or stem + suffix when two files share a stem.
    """
    lib = Path(library_dir)
    if not lib.is_dir():
        raise FileNotFoundError(f"library folder not found: {lib}")
    files = sorted(
        p for p in lib.iterdir() if p.is_file() and p.suffix.lower() in PART_SUFFIXES and not p.name.startswith(".")
    )
    stems: dict[str, int] = {}
    for p in files:
        stems[p.stem] = stems.get(p.stem, 0) + 1
    return [(p.stem if stems[p.stem] == 1 else f"{p.stem}_{p.suffix.lstrip('.').lower()}", p) for p in files]


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _settings_key(settings: Mapping[str, Any]) -> str:
    return _sha256(json.dumps(settings, sort_keys=True, default=str).encode())


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _error_row(name: str, path: Path, msg: str, time_s: float) -> dict[str, Any]:
    return {
        "part": name,
        "file": str(path),
        "case": None,
        "samples": None,
        "mean_abs_um": None,
        "max_abs_um": None,
        "improvement": None,
        "vs_initial": None,
        "fallback": None,
        "time_s": time_s,
        "status": "error",
        "error": msg,
        "result_path": None,
    }


# ----------------------------------------------------------------- one part


def run_part(name: str, path: str, settings: Mapping[str, Any], out_dir: str, key: str) -> list[dict[str, Any]]:
    """One batch task: the pipeline on one part, then its rows.

    Parameters
    ----------
    name : str
        The part's name (its folder under ``out_dir``).
    path : str
        The part program.
    settings : mapping
        Validated settings (:func:`load_settings`); ``<stem>.job.toml`` next to
        the part overrides them.
    out_dir : str
        The batch's result folder.
    key : str
        SHA-256 of part and settings, recorded in ``done.json``.

    Returns
    -------
    list of dict
        One row per case (``mean_abs_um``/``max_abs_um`` in µm, ``time_s`` in s,
        ``improvement`` against the first case, ``vs_initial`` against the case's
        initial gains, ``fallback``), also written to
        ``out_dir/<name>/done.json``. Never raises for a part failure: the part
        gets one row with ``status = "error"``.
    """
    t_start = time.perf_counter()
    part_path = Path(path)
    part_dir = Path(out_dir) / name
    try:
        s = dict(settings)
        source = "settings"
        override = part_path.with_name(part_path.stem + ".job.toml")
        if override.is_file():
            try:
                job = tomllib.loads(override.read_text())
            except tomllib.TOMLDecodeError as e:
                raise ValueError(f"{override.name}: malformed TOML: {e}") from None
            source = override.name
            s = validate_settings(merge_settings(s, job), override.parent, source=source)
        out = run_job(_part_job(s, part_path, part_dir, source), by_case_name=True, summary=False)
        rows: list[dict[str, Any]] = []
        first_mean = None
        for case, res in out["results"].items():
            mean = res.mean_abs_um
            if first_mean is None:
                first_mean = mean
            rows.append(
                {
                    "part": name,
                    "file": str(part_path),
                    "case": case,
                    "samples": int(out["samples"]),
                    "mean_abs_um": float(mean),
                    "max_abs_um": float(res.metrics["max_abs_um"]),
                    "improvement": None if not rows or first_mean == 0 else 1.0 - mean / first_mean,
                    "vs_initial": res.vs_initial,
                    "fallback": bool(res.counts.get("fallback", False)),
                    "time_s": out["times"][case],
                    "status": "ok",
                    "error": None,
                    "result_path": out["paths"]["results"][case],
                }
            )
    except Exception as e:  # recorded, not raised: one failing part must not stop the batch
        msg = f"{type(e).__name__}: {e}".splitlines()[0]
        rows = [_error_row(name, part_path, msg, time.perf_counter() - t_start)]
        detail = traceback.format_exc()
    else:
        detail = None
    marker = {
        "format": "oga-rs batch part 1",
        "part": name,
        "file": str(part_path),
        "key": key,
        "status": rows[0]["status"],
        "rows": rows,
        "traceback": detail,
    }
    _atomic_write_bytes(part_dir / MARKER_NAME, json.dumps(marker, indent=1).encode())
    return rows


def _worker_init() -> None:
    # One part per process: keep the Rust core's thread pool to one thread so
    # N workers do not oversubscribe N cores. Ctrl-C is the parent's business
    # (it cancels and terminates the pool); workers ignore SIGINT.
    import signal

    os.environ.setdefault("RAYON_NUM_THREADS", "1")
    signal.signal(signal.SIGINT, signal.SIG_IGN)


# ----------------------------------------------------------------- driver


def _part_key(path: Path, settings: Mapping[str, Any]) -> str:
    """SHA-256 of the part file, its override file (if any) and the settings."""
    h = hashlib.sha256(path.read_bytes())
    override = path.with_name(path.stem + ".job.toml")
    if override.is_file():
        h.update(b"\0override\0" + override.read_bytes())
    h.update(b"\0settings\0" + _settings_key(settings).encode())
    return h.hexdigest()


def _read_marker(out_dir: Path, name: str, key: str) -> list[dict[str, Any]] | None:
    p = out_dir / name / MARKER_NAME
    try:
        m = json.loads(p.read_text())
    except (OSError, ValueError):
        return None
    if m.get("key") != key or m.get("status") != "ok":
        return None
    rows = m.get("rows") or []
    if not all(r.get("result_path") and (Path(r["result_path"]) / "result.json").exists() for r in rows):
        return None
    return rows


def _write_table(rows: list[dict[str, Any]], path: Path, order: list[str], cases: list[str]) -> pl.DataFrame:
    rank = {n: i for i, n in enumerate(order)}
    crank = {c: i for i, c in enumerate(cases)}
    rows = sorted(rows, key=lambda r: (rank.get(r["part"], len(rank)), crank.get(r["case"], -1)))
    df = pl.DataFrame(rows, schema=SCHEMA) if rows else pl.DataFrame(schema=SCHEMA)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        df.write_parquet(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return df


class BatchInterrupted(KeyboardInterrupt):
    """Ctrl-C during a batch; ``table`` holds the rows of the finished parts
    (also written to ``batch_results.parquet``)."""

    def __init__(self, table: pl.DataFrame):
        super().__init__("batch interrupted")
        self.table = table


def run_batch(
    library_dir: str | os.PathLike[str],
    settings: Mapping[str, Any] | None = None,
    out_dir: str | os.PathLike[str] | None = None,
    engine: str = "local",
    scheduler: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    *,
    job: str | os.PathLike[str] | None = None,
    on_part: Callable[[str, list[dict[str, Any]]], None] | None = None,
) -> pl.DataFrame:
    """Run every part of ``library_dir`` through planning and the cases.

    Parameters
    ----------
    library_dir : path
        Folder of part programs (see :data:`PART_SUFFIXES`), each optionally
        with ``<stem>.job.toml`` overrides.
    settings : dict, optional
        Batch settings over :data:`DEFAULT_SETTINGS` (and over ``job``).
    out_dir : path, optional
        Result folder (default ``./oga-batch``): ``batch_results.parquet`` and
        ``<part>/<case>/`` saved search results, ``<part>/done.json`` markers.
    engine : ``"local"`` | ``"dask"``
        Local process pool, or ``dask.distributed``.
    scheduler : str, optional
        Dask scheduler address; without it a ``LocalCluster`` of ``workers``
        (default 2) single-threaded worker processes is started and closed.
    workers : int, optional
        Local processes (default ``os.cpu_count()``) or LocalCluster workers.
    progress : bool
        Show a rich progress bar of parts done.
    job : path, optional
        TOML job file with the settings keys.
    on_part : callable, optional
        Called as ``on_part(name, rows)`` in this process when a part finishes.

    Returns
    -------
    polars.DataFrame
        One row per part and case (``part, file, case, samples, mean_abs_um,
        max_abs_um, improvement`` (vs the first case), ``vs_initial`` (vs the
        case's initial gains, unitless), ``fallback``, ``time_s`` (s),
        ``status, error, result_path``); a failing part has one ``error`` row.
        The same table is in ``out_dir/batch_results.parquet``;
        :func:`last_run_counts` gives the parts run, skipped and failed.

    Ctrl-C cancels the pending parts, shuts the pool/cluster down, writes the
    table of the finished parts and raises :class:`BatchInterrupted`.
    """
    if engine not in ("local", "dask"):
        raise ValueError(f"engine must be 'local' or 'dask', got {engine!r}")
    if workers is not None and workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    s = load_settings(job, settings)
    parts = find_parts(library_dir)
    out = Path(out_dir) if out_dir is not None else Path.cwd() / "oga-batch"
    out.mkdir(parents=True, exist_ok=True)
    names = [n for n, _ in parts]

    done_rows: list[dict[str, Any]] = []
    todo: list[tuple[str, Path, str]] = []
    for name, path in parts:
        key = _part_key(path, s)
        rows = _read_marker(out, name, key)
        if rows is None:
            todo.append((name, path, key))
        else:
            done_rows.extend(rows)
    global LAST_RUN
    LAST_RUN = {"parts": len(parts), "skipped": len(parts) - len(todo), "run": 0, "failed": 0}

    results: list[dict[str, Any]] = list(done_rows)
    table_path = out / RESULTS_NAME

    def finished(name: str, rows: list[dict[str, Any]]) -> None:
        results.extend(rows)
        LAST_RUN["run"] += 1
        LAST_RUN["failed"] += int(any(r["status"] != "ok" for r in rows))
        if on_part is not None:
            on_part(name, rows)

    bar = _progress(progress, len(parts), len(parts) - len(todo))
    try:
        with bar as (advance):
            if todo:
                if engine == "local":
                    _run_local(todo, s, out, workers, finished, advance)
                else:
                    _run_dask(todo, s, out, scheduler, workers, finished, advance)
    except KeyboardInterrupt:
        # Parts whose worker wrote the marker before the driver saw the result
        # are finished too.
        have = {r["part"] for r in results}
        for name, _, key in todo:
            if name not in have and (rows := _read_marker(out, name, key)) is not None:
                results.extend(rows)
        table = _write_table(results, table_path, names, s["cases"]["run"])
        raise BatchInterrupted(table) from None
    return _write_table(results, table_path, names, s["cases"]["run"])


LAST_RUN: dict[str, int] = {}
"""Counts of the last :func:`run_batch` in this process: parts, skipped, run, failed."""


def last_run_counts() -> dict[str, int]:
    """``{"parts", "skipped", "run", "failed"}`` of the last :func:`run_batch`."""
    return dict(LAST_RUN)


class _progress:
    def __init__(self, enabled: bool, total: int, completed: int):
        self.enabled, self.total, self.completed = enabled, total, completed
        self._p = None

    def __enter__(self):
        if not self.enabled:
            return lambda name: None
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

        p = self._p = Progress(
            TextColumn("[bold]batch[/bold] {task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            transient=False,
        )
        p.__enter__()
        task = p.add_task("parts", total=self.total, completed=self.completed)
        return lambda name: p.update(task, advance=1, description=name)

    def __exit__(self, *exc):
        if self._p is not None:
            self._p.__exit__(*exc)
        return False


def _run_local(todo, s, out, workers, finished, advance) -> None:
    n = min(workers or os.cpu_count() or 1, len(todo))
    # spawn, not fork: the parent holds Polars/Rayon thread pools.
    pool = cf.ProcessPoolExecutor(
        max_workers=n, mp_context=multiprocessing.get_context("spawn"), initializer=_worker_init
    )
    futures = {}
    try:
        futures = {pool.submit(run_part, name, str(path), s, str(out), key): (name, path) for name, path, key in todo}
        for fut in cf.as_completed(futures):
            name, path = futures[fut]
            try:
                rows = fut.result()
            except Exception as e:  # the worker process died (crash, OOM kill)
                rows = [_error_row(name, path, f"{type(e).__name__}: {e}".splitlines()[0], 0.0)]
            finished(name, rows)
            advance(name)
    except BaseException:
        for f in futures:
            f.cancel()
        procs = list(getattr(pool, "_processes", {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:  # parts in flight are dropped (no marker: a re-run redoes them)
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join(timeout=5)
        raise
    else:
        pool.shutdown(wait=True)


def _run_dask(todo, s, out, scheduler, workers, finished, advance) -> None:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise RuntimeError("engine 'dask' needs dask.distributed: pip install 'oga-rs[dask]'") from None
    import logging

    cluster = None
    client = None
    futures = []
    try:
        if scheduler is None:
            with warnings.catch_warnings():
                # Without a dashboard the scheduler still serves its HTTP routes on
                # port 8787 by default, and moves to a free port with a UserWarning
                # when another cluster holds it: harmless here, nothing uses them
                # (tornado drops the socket of the failed bind unclosed, hence the
                # ResourceWarning).
                warnings.filterwarnings("ignore", message=r"Port \d+ is already in use", category=UserWarning)
                warnings.filterwarnings("ignore", message=r"unclosed <socket", category=ResourceWarning)
                cluster = LocalCluster(
                    n_workers=workers or 2,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=None,  # pyright: ignore[reportArgumentType]  (None: no dashboard)
                    silence_logs=logging.ERROR,
                    env={"RAYON_NUM_THREADS": "1"},
                )
            client = Client(cluster)
        else:
            client = Client(scheduler)
        # pure=False: a re-submitted part is recomputed, never served from a cache.
        futures = [
            client.submit(run_part, name, str(path), s, str(out), key, key=f"oga-part-{name}-{key[:16]}", pure=False)
            for name, path, key in todo
        ]
        meta = {f.key: (name, path) for f, (name, path, _) in zip(futures, todo)}
        for fut in as_completed(futures):
            name, path = meta[fut.key]
            try:
                rows = fut.result()
            except Exception as e:  # the worker died or the task was lost
                rows = [_error_row(name, path, f"{type(e).__name__}: {e}".splitlines()[0], 0.0)]
            finished(name, rows)
            advance(name)
    except BaseException:
        if client is not None and futures:
            try:
                client.cancel(futures)
            except Exception:
                pass
        raise
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
