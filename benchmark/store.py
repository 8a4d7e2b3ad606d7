"""The trace store: every run's time traces in one HDF5 file per suite, ``<out>/<suite>/runs.h5``.

Layout (``LAYOUT_VERSION`` 1). Every array is stored chunked with the Fletcher-32 checksum
filter (damage is detected when it is read); arrays that deflate well (flags, logged
diagnostics, the time axis, all-zero controls) are also gzip-compressed with the shuffle
filter, noise-like traces that would shrink by less than 40 % are not (deflating them costs
more time than it saves space). gzip, shuffle and Fletcher-32 are HDF5's built-in filters::

    /                              attrs: layout_version, suite, created_by
    /tests/<test>/                 one group per test (shared by the algorithms of a sweep)
        t            (n,)  s       sample times k / fs
        y_ol         (n,)          open-loop residual (baseline controller alone)
        y_noise      (n,)          noise-only open loop (same noise, no disturbance)
        disturbance  (n,)          the disturbance record p of the test
        disturbance_in (n,)        the disturbance at the plant input, ``d_in`` of
                                   :mod:`benchmark.simulate` (input-entry components and
                                   the plant's input noise, e.g. the HDD's rotational
                                   vibration at the VCM input); only when the loop has one
                                   (a plant whose disturbance or noise enters at its input,
                                   or a test with ``entry = "input"`` components)
        attrs: fs, test_id, data_key (digest of suite, plant, seed and test)
    /plants/<plant key>/           frequency responses of the plant's models, on a grid
        f_hz (nf,), nominal_re, nominal_im, controller_re, controller_im
        attrs: plant, plant_model, fs, has_nominal
    /runs/<run id>/                one group per (plant, suite, test, algorithm label, seed)
        t, y_ol, y_noise, disturbance   hard links to the test group's datasets
        disturbance_in                  (and this one, when the test has it)
        y            (n,)          closed-loop residual
        u            (n,)          applied (saturated) control
        a            (n,)          the algorithm's contribution
        info/<name>                the algorithm's diagnostics (``info()``; scalars as attributes of
                                   ``info``): logs of one row every
                                   ``info/log_interval`` samples (the algorithm's ``log_interval``
                                   times the store's stride: logs longer than 4096 rows keep one
                                   row in ``stride``, attribute ``info.attrs['stride']``) and scalars
        design/m_sos               the nominal inverse used by an observer (``z^-d M`` as SOS), if any
        attrs: run_id, spec (JSON: the run's description, parameters, test definition, plant,
               configuration), row (JSON: the result row, every metric), arb_bench_version,
               git_commit, seed, plant_model, noise_source, fs, diverged_at, test_id,
               algorithm_label, plant_key, spec_key, and last of all ``finished`` (= spec_key)

A run id is ``<plant>__<suite>__<test>__<algorithm label>__s<seed>`` (the label made
file-name safe by :func:`benchmark.results.slug`), e.g.
``gipsa-active-suspension__level1__step-70__anbdo-multiq__s0``.

Crash safety. The per-run JSON rows (``runs/<alg>/<test>.json``, written atomically after
the run's group) stay the resume record. Each group is written under an exclusive
``fcntl.flock`` on ``runs.h5.lock``, the file flushed and closed after each run, and the
``finished`` attribute is written last: a group without it (a writer killed mid-run) is
never taken for a finished run. A row is reused only when its group is finished with the
same specification key. A file HDF5 cannot open (a writer killed while the library was
updating its metadata) is moved aside as ``runs.h5.corrupt-<UTC time>`` with a notice and
the traces are recomputed. A sweep holds an exclusive lock on ``<suite>/.sweep.lock`` for
its whole duration, so a second sweep into the same folder is refused with a one-line
error; readers (plots, report, show) take a shared lock on ``runs.h5.lock``.
"""
from __future__ import annotations

import contextlib
import fcntl
import functools
import json
import os
import subprocess
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import BenchmarkError
from .results import _plain, slug

__all__ = ["STORE_NAME", "LAYOUT_VERSION", "StoreError", "StoreBusyError", "RunRecord", "TraceStore",
           "run_id", "git_commit", "sweep_lock", "find_run", "suite_stores"]

STORE_NAME = "runs.h5"
"""File name of a suite's trace store."""
LAYOUT_VERSION = 1
"""Version of the layout described in the module docstring."""
_TEST_ARRAYS = ("t", "y_ol", "y_noise", "disturbance")
"""The datasets every test group holds (``disturbance_in`` only when the loop has a plant-input record)."""
_COMPRESSION = {"compression": "gzip", "compression_opts": 1, "shuffle": True, "fletcher32": True}
_MIN_CHUNKED = 64   # smaller arrays are stored contiguous (filters need chunks, not worth it)


class StoreError(BenchmarkError):
    """A trace store that cannot be read, or a run that is not in it."""


class StoreBusyError(StoreError):
    """Another sweep is writing into the same results folder."""


def run_id(plant: str, suite: str, test_id: str, label: str, seed: int) -> str:
    """Readable id of one run: ``<plant>__<suite>__<test>__<label>__s<seed>``.

    Parameters
    ----------
    plant, suite, test_id, label : str
        Plant name, suite name, test id and algorithm label (made file-name safe).
    seed : int
        Root seed of the sweep.

    Returns
    -------
    str
    """
    return "__".join([slug(plant), slug(suite), slug(test_id), slug(label), f"s{int(seed)}"])


@functools.lru_cache(maxsize=1)
def git_commit() -> str:
    """The repository's commit (``-dirty`` when the package's files differ from it), or ``unknown``."""
    root = Path(__file__).resolve().parent
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True,
                              timeout=10)
        if head.returncode != 0:
            return "unknown"
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", "."], cwd=root,
                               capture_output=True, text=True, timeout=10)
        return head.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


@contextlib.contextmanager
def _flock(path: Path, exclusive: bool, blocking: bool = True) -> Iterator[Any]:
    path.parent.mkdir(parents=True, exist_ok=True)
    fh = open(path, "a+")
    try:
        flags = (fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH) | (0 if blocking else fcntl.LOCK_NB)
        fcntl.flock(fh.fileno(), flags)
        yield fh
    finally:
        fh.close()   # closing releases the lock (the kernel also does when the process dies)


@contextlib.contextmanager
def sweep_lock(folder: Path) -> Iterator[None]:
    """Hold ``<folder>/.sweep.lock`` exclusively for a sweep; refuse when another sweep holds it.

    Raises
    ------
    StoreBusyError
        Another process runs a sweep into ``folder``.
    """
    path = Path(folder) / ".sweep.lock"
    try:
        with _flock(path, exclusive=True, blocking=False) as fh:
            fh.seek(0)
            fh.truncate()
            fh.write(f"{os.getpid()}\n")
            fh.flush()
            yield
    except BlockingIOError:
        try:
            pid = path.read_text().strip() or "?"
        except OSError:
            pid = "?"
        raise StoreBusyError(f"{folder}: another run is writing into this results folder (pid {pid}); "
                             "wait for it to finish or use --out elsewhere") from None


def _dataset(group, name: str, data) -> None:
    arr = np.asarray(data)
    if arr.dtype.kind not in "fiub":
        return
    if arr.dtype.kind == "b":
        arr = arr.astype(np.uint8)
    if arr.ndim and arr.size >= _MIN_CHUNKED:
        # one chunk per array up to 4 MiB (fewer chunks: faster to write, same ratio); deflate
        # only what it shrinks (flags, steps, logs) and not noise-like traces it barely does
        chunks = arr.shape if arr.nbytes <= 4 << 20 else True
        opts = _COMPRESSION if _worth_compressing(arr) else {"fletcher32": True}
        group.create_dataset(name, data=arr, chunks=chunks, **opts)
    else:
        group.create_dataset(name, data=arr)


_COMPRESS_BELOW = 0.6
"""An array is deflated when a sample of it (byte-shuffled, zlib level 1) shrinks below this ratio."""


MAX_INFO_ROWS = 4096
"""Diagnostic logs longer than this are kept one row in ``stride`` (the store's decimation)."""


def decimate_info(info: Mapping[str, Any], max_rows: int = MAX_INFO_ROWS) -> tuple[int, dict]:
    """The diagnostics as stored: logs of more than ``max_rows`` rows keep every ``stride``-th row.

    Parameters
    ----------
    info : mapping
        ``Algorithm.info()``: logs (one row every ``log_interval`` samples) and scalars.
    max_rows : int
        Longest log kept whole.

    Returns
    -------
    stride : int
        Rows of the logs kept: ``0, stride, 2 stride, ...``; ``log_interval`` is multiplied by it,
        so row ``j`` of a stored log is still sample ``j * log_interval``.
    kept : dict
    """
    rows = max((np.shape(v)[0] for v in info.values() if np.ndim(v) >= 1), default=0)
    stride = max(1, -(-rows // max_rows))
    kept = {}
    for name, value in info.items():
        arr = np.asarray(value)
        if arr.dtype.kind not in "fiub":
            continue
        if stride > 1 and arr.ndim >= 1 and arr.shape[0] == rows:
            arr = arr[::stride]
        kept[name] = arr
    if stride > 1 and "log_interval" in kept and kept["log_interval"].ndim == 0:
        kept["log_interval"] = np.asarray(int(kept["log_interval"]) * stride)
    return stride, kept


def _worth_compressing(arr: np.ndarray) -> bool:
    """Whether gzip+shuffle pays on ``arr``: four 8 KiB blocks spread over it, byte-shuffled,
    deflate below ``_COMPRESS_BELOW``."""
    import zlib

    flat = np.ascontiguousarray(arr).reshape(-1)
    block = 8192 // max(arr.itemsize, 1)
    if flat.size > 4 * block:
        starts = np.linspace(0, flat.size - block, 4).astype(int)
        flat = np.concatenate([flat[i:i + block] for i in starts])
    raw = flat.view(np.uint8).reshape(-1, flat.itemsize).T.tobytes()
    return len(zlib.compress(raw, 1)) < _COMPRESS_BELOW * max(len(raw), 1)


@dataclass
class RunRecord:
    """One stored run, read back from the store.

    Attributes
    ----------
    run_id : str
    arrays : dict
        ``t``, ``y`` (closed loop), ``y_ol``, ``y_noise``, ``disturbance``, ``u``, ``a`` and,
        when the loop has a record at the plant input, ``disturbance_in``.
    info : dict
        The algorithm's diagnostics.
    design : dict
        ``m_sos`` of an observer's nominal inverse, when stored.
    attrs : dict
        Scalar attributes (seed, fs, versions, commit, ...).
    spec, row : dict
        The run's specification and its result row (metrics), decoded from JSON.
    plant : dict
        The plant's frequency responses (``f_hz``, complex ``nominal`` or None, ``controller``).
    """

    run_id: str
    arrays: dict[str, np.ndarray]
    info: dict[str, np.ndarray]
    design: dict[str, np.ndarray]
    attrs: dict[str, Any]
    spec: dict
    row: dict
    plant: dict = field(default_factory=dict)

    @property
    def fs(self) -> float:
        """Sampling rate (Hz)."""
        return float(self.attrs["fs"])


def _attr(value):
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.generic):
        return value.item()
    return value


class TraceStore:
    """The HDF5 trace store of one suite folder (see the module docstring for the layout).

    Parameters
    ----------
    folder : path
        The suite's results folder (``<out>/<suite>``).
    notice : callable, optional
        Receives one line when a damaged file is moved aside.
    """

    def __init__(self, folder: str | Path, notice: Callable[[str], None] | None = None):
        self.folder = Path(folder)
        self.path = self.folder / STORE_NAME
        self.lock_path = self.folder / f"{STORE_NAME}.lock"
        self.notice = notice

    # -- reading ----------------------------------------------------------------------------
    @contextlib.contextmanager
    def _read(self):
        import h5py

        with _flock(self.lock_path, exclusive=False):
            try:
                fh = h5py.File(self.path, "r")
            except FileNotFoundError:
                raise StoreError(f"{self.path}: no trace store (run the suite first)") from None
            except OSError as exc:
                raise StoreError(f"{self.path}: not a readable HDF5 trace store ({str(exc).splitlines()[0]})") \
                    from None
            with fh:
                yield fh

    def finished(self) -> dict[str, str]:
        """``{run id: spec key}`` of every finished run; a damaged file is moved aside (empty result)."""
        import h5py

        if not self.path.exists():
            return {}
        with _flock(self.lock_path, exclusive=True):
            try:
                with h5py.File(self.path, "r") as fh:
                    runs = fh.get("runs")
                    out = {}
                    for name in (runs.keys() if runs is not None else ()):
                        value = runs[name].attrs.get("finished")
                        if value is not None:
                            out[name] = _attr(value)
                    return out
            except Exception as exc:  # noqa: BLE001 - any unreadable file is moved aside and recomputed
                self._move_aside(exc)
                return {}

    def _move_aside(self, exc: Exception) -> None:
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        target = self.path.with_name(f"{STORE_NAME}.corrupt-{stamp}")
        os.replace(self.path, target)
        line = (f"{self.path}: unreadable trace store ({type(exc).__name__}); moved aside to {target.name}, "
                "its runs are recomputed")
        (self.notice or (lambda s: print(s, file=__import__("sys").stderr)))(line)

    def run_ids(self) -> list[str]:
        """Ids of the finished runs, sorted."""
        with self._read() as fh:
            runs = fh.get("runs")
            return sorted(n for n in (runs.keys() if runs is not None else ())
                          if runs[n].attrs.get("finished") is not None)

    def rows(self) -> list[dict]:
        """The result rows of the finished runs (with ``run_id``), in id order."""
        out = []
        with self._read() as fh:
            runs = fh.get("runs")
            for name in sorted(runs.keys() if runs is not None else ()):
                g = runs[name]
                if g.attrs.get("finished") is not None:
                    row = json.loads(_attr(g.attrs["row"]))
                    row["run_id"] = name
                    out.append(row)
        return out

    def read(self, rid: str, *, traces: bool = True) -> RunRecord:
        """Read one finished run.

        Parameters
        ----------
        rid : str
            Run id.
        traces : bool
            Read the time traces (False: attributes, diagnostics and design only).

        Raises
        ------
        StoreError
            The run is not in the store, not finished, or its data are damaged.
        """
        with self._read() as fh:
            g = fh.get(f"runs/{rid}")
            if g is None or g.attrs.get("finished") is None:
                raise StoreError(f"{self.path}: no finished run '{rid}'")
            try:
                attrs = {k: _attr(v) for k, v in g.attrs.items()}
                arrays = {k: g[k][()] for k in ("t", "y", "y_ol", "y_noise", "disturbance", "disturbance_in",
                                                 "u", "a")
                          if traces and k in g}
                info = {}
                if "info" in g:
                    info = {k: np.asarray(_attr(v)) for k, v in g["info"].attrs.items() if k != "stride"}
                    info.update({k: g["info"][k][()] for k in g["info"]})
                design = {k: g["design"][k][()] for k in g["design"]} if "design" in g else {}
                plant = {}
                pk = attrs.get("plant_key")
                if pk and f"plants/{pk}" in fh:
                    pg = fh[f"plants/{pk}"]
                    plant = {"f_hz": pg["f_hz"][()], "controller": pg["controller_re"][()] + 1j * pg["controller_im"][()],
                             "nominal": (pg["nominal_re"][()] + 1j * pg["nominal_im"][()]) if "nominal_re" in pg
                             else None}
            except OSError as exc:   # a Fletcher-32 mismatch, a truncated chunk
                raise StoreError(f"{self.path}: run '{rid}' is damaged ({str(exc).splitlines()[0]})") from None
        return RunRecord(rid, arrays, info, design, attrs, json.loads(attrs.pop("spec", "{}")),
                         json.loads(attrs.pop("row", "{}")), plant)

    # -- writing ----------------------------------------------------------------------------
    def write_run(self, rid: str, *, key: str, arrays: Mapping[str, np.ndarray], info: Mapping[str, Any],
                  attrs: Mapping[str, Any], test: Mapping[str, Any], plant: Mapping[str, Any] | None = None,
                  design: Mapping[str, np.ndarray] | None = None) -> None:
        """Write one run's group (replacing an older one), the test's shared group and the plant's.

        Parameters
        ----------
        rid : str
            Run id.
        key : str
            Specification key of the run, written last as the ``finished`` attribute.
        arrays : mapping
            ``y``, ``u``, ``a`` of the closed loop.
        info : mapping
            The algorithm's diagnostics (numeric arrays and scalars; others are skipped).
        attrs : mapping
            Attributes of the run group; dicts and lists are stored as JSON.
        test : mapping
            ``test_id``, ``data_key``, ``fs``, ``y_ol``, ``y_noise``, ``disturbance`` and, optional,
            ``disturbance_in`` (the plant-input record ``d_in``; None or absent: the loop has none).
        plant : mapping, optional
            ``plant_key`` and the responses (``f_hz``, ``nominal`` complex or None, ``controller``).
        design : mapping, optional
            Arrays of the algorithm's design (``m_sos``).
        """
        import h5py

        self.folder.mkdir(parents=True, exist_ok=True)
        with _flock(self.lock_path, exclusive=True):
            try:
                self._write(h5py.File(self.path, "a"), rid, key, arrays, info, attrs, test, plant, design)
            except OSError as exc:   # damaged by an earlier kill (unopenable, or metadata that fails on write)
                if not self.path.exists() or self._readable():   # e.g. a full disk: not the file's fault
                    raise StoreError(f"{self.path}: cannot write run '{rid}' ({str(exc).splitlines()[0]})") from None
                self._move_aside(exc)
                self._write(h5py.File(self.path, "a"), rid, key, arrays, info, attrs, test, plant, design)

    def _readable(self) -> bool:
        """Whether the file opens and every group's attributes read (called under the lock)."""
        import h5py

        try:
            with h5py.File(self.path, "r") as fh:
                fh.visititems(lambda name, obj: dict(obj.attrs) and None)
            return True
        except Exception:  # noqa: BLE001 - any failure means damaged
            return False

    def _write(self, fh, rid, key, arrays, info, attrs, test, plant, design) -> None:
        """Write the run into the open file ``fh`` (closed on return), ``finished`` last."""
        with fh:
            if "layout_version" not in fh.attrs:
                fh.attrs["layout_version"] = LAYOUT_VERSION
                fh.attrs["suite"] = str(attrs.get("suite", ""))
                fh.attrs["created_by"] = "arb-bench (benchmark.store)"
            tg = self._test_group(fh, test)
            if plant is not None:
                self._plant_group(fh, plant)
            runs = fh.require_group("runs")
            if rid in runs:
                del runs[rid]
            g = runs.create_group(rid)
            for name in _TEST_ARRAYS + ("disturbance_in",):
                if name in tg:
                    g[name] = tg[name]   # hard link: stored once per test, readable from every run
            for name in ("y", "u", "a"):
                _dataset(g, name, np.asarray(arrays[name], dtype=float))
            ig = g.create_group("info")
            stride, kept = decimate_info(info)
            ig.attrs["stride"] = stride
            for name, value in kept.items():
                if np.ndim(value) == 0:
                    ig.attrs[name] = value    # scalars (counts, log_interval) as attributes of info/
                else:
                    _dataset(ig, name, value)
            if design:
                dg = g.create_group("design")
                for name, value in design.items():
                    _dataset(dg, name, value)
            g.attrs["run_id"] = rid
            for name, value in attrs.items():
                if isinstance(value, (dict, list, tuple)):
                    value = json.dumps(_plain(value), sort_keys=True, default=str)
                g.attrs[name] = "" if value is None else value
            g.attrs["spec_key"] = key
            fh.flush()
            g.attrs["finished"] = key   # last: a group without it is an unfinished write
            fh.flush()

    @staticmethod
    def _test_group(fh, test: Mapping[str, Any]):
        tests = fh.require_group("tests")
        name = slug(str(test["test_id"]))
        tg = tests.get(name)
        names = _TEST_ARRAYS + (("disturbance_in",) if test.get("disturbance_in") is not None else ())
        if tg is not None and _attr(tg.attrs.get("data_key", "")) == test["data_key"] \
                and all(k in tg for k in names):
            return tg
        if tg is not None:
            del tests[name]   # runs of an older definition keep their own links to the old data
        tg = tests.create_group(name)
        fs = float(test["fs"])
        n = np.asarray(test["y_ol"]).size
        _dataset(tg, "t", np.arange(n) / fs)
        for k in names[1:]:
            _dataset(tg, k, np.asarray(test[k], dtype=float))
        tg.attrs["fs"] = fs
        tg.attrs["test_id"] = str(test["test_id"])
        tg.attrs["data_key"] = test["data_key"]
        return tg

    @staticmethod
    def _plant_group(fh, plant: Mapping[str, Any]) -> None:
        plants = fh.require_group("plants")
        if plant["plant_key"] in plants:
            return
        pg = plants.create_group(plant["plant_key"])
        _dataset(pg, "f_hz", plant["f_hz"])
        for name in ("nominal", "controller"):
            value = plant.get(name)
            if value is not None:
                _dataset(pg, f"{name}_re", np.real(value))
                _dataset(pg, f"{name}_im", np.imag(value))
        for k in ("plant", "plant_model", "fs"):
            pg.attrs[k] = plant.get(k, "")
        pg.attrs["has_nominal"] = plant.get("nominal") is not None


def suite_stores(results: str | Path) -> list[Path]:
    """Suite folders under ``results`` that hold a trace store, sorted by name."""
    root = Path(results)
    return sorted(p.parent for p in root.glob(f"*/{STORE_NAME}")) if root.is_dir() else []


def find_run(results: str | Path, rid: str) -> tuple[TraceStore, str]:
    """The store and the full id of a run given by its id, or by a part of it matching one run.

    Raises
    ------
    StoreError
        No run, or several runs, match.
    """
    folders = suite_stores(results)
    parts = rid.split("__")
    if len(parts) >= 2:   # the suite is the id's second field: look there first
        folders = sorted(folders, key=lambda f: f.name != parts[1])
    matches = []
    for folder in folders:
        store = TraceStore(folder)
        try:
            ids = store.run_ids()
        except StoreError:
            continue
        if rid in ids:
            return store, rid
        matches += [(store, i) for i in ids if rid in i]
    if len(matches) == 1:
        return matches[0]
    if not matches:
        raise StoreError(f"{results}: no stored run matches '{rid}' (see 'python -m benchmark show --list')")
    names = ", ".join(i for _, i in matches[:5]) + (" ..." if len(matches) > 5 else "")
    raise StoreError(f"{results}: {len(matches)} stored runs match '{rid}' ({names}); give the full id")
