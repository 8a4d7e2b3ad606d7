"""Reading and validating the project's plain-data files (TOML).

Only plain data is read: TOML through :mod:`tomllib`, MATLAB files through
:func:`scipy.io.loadmat`; nothing from a file is ever evaluated or unpickled.
Every check raises :class:`~benchmark.errors.ConfigError` naming the file, the
dotted field and what was expected.
"""
from __future__ import annotations

import copy
import functools
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

import numpy as np

from .errors import ConfigError

__all__ = ["REPO_ROOT", "PACKAGE_DATA", "data_dir", "read_toml", "load_mat_vector", "Table"]

REPO_ROOT = Path(__file__).resolve().parents[1]
PACKAGE_DATA = Path(__file__).resolve().parent / "data"
"""Where an installed wheel holds the ``plants`` and ``scenarios`` folders of the repository."""

_DATA_ENV = {"plants": "ARB_PLANTS_DIR", "scenarios": "ARB_SCENARIOS_DIR"}


def data_dir(kind: str) -> Path:
    """Folder of the ``plants`` or ``scenarios`` definitions.

    ``ARB_PLANTS_DIR`` / ``ARB_SCENARIOS_DIR`` override it. Otherwise an installed wheel
    uses the copies packaged as ``benchmark/data/<kind>`` (the build maps the repository's
    top-level folders there), and a source checkout or editable install the repository's
    top-level ``plants/`` and ``scenarios/``.
    """
    env = os.environ.get(_DATA_ENV[kind])
    if env:
        return Path(env)
    packaged = PACKAGE_DATA / kind
    return packaged if packaged.is_dir() else REPO_ROOT / kind


@functools.lru_cache(maxsize=64)
def _parsed_toml(path: str, mtime_ns: int, size: int) -> dict:
    """The parsed file, cached while its modification time and size stay the same."""
    with open(path, "rb") as fh:
        return tomllib.load(fh)


def read_toml(path: Path) -> "Table":
    """Parse a TOML file into a validating :class:`Table` (a file read again unchanged is parsed
    once: a sweep reads the published tables for every table it writes)."""
    path = Path(path)
    try:
        stat = path.stat()
        if not path.is_file():
            raise IsADirectoryError(str(path))
        data = copy.deepcopy(_parsed_toml(str(path), stat.st_mtime_ns, stat.st_size))
    except FileNotFoundError:
        raise ConfigError(path, "(file)", "file not found") from None
    except IsADirectoryError:
        raise ConfigError(path, "(file)", "a TOML file, found a folder") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(path, "(file)", f"a UTF-8 text file (byte {exc.start} is not UTF-8: binary?)") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(path, "(syntax)", f"valid TOML ({exc})") from None
    except OSError as exc:
        raise ConfigError(path, "(file)", f"a readable file ({exc.strerror or exc})") from None
    return Table(data, str(path), "")


_TYPE_WORDS = {float: "a number", int: "an integer", str: "a string", bool: "true or false",
               list: "an array", dict: "a table"}


class Table:
    """A TOML table that knows where it came from, for precise error messages.

    Parameters
    ----------
    data : Mapping
        Parsed TOML table.
    source : str
        File name, used in error messages.
    path : str
        Dotted path of this table inside the file.
    """

    def __init__(self, data: Mapping[str, Any], source: str, path: str):
        self.data, self.source, self.path = dict(data), source, path

    def field(self, key: str) -> str:
        """Dotted name of ``key`` inside this table."""
        return f"{self.path}.{key}" if self.path else key

    def error(self, key: str, expected: str) -> ConfigError:
        """Build the error for a bad ``key``."""
        return ConfigError(self.source, self.field(key), expected)

    def check_keys(self, allowed: set[str] | frozenset[str]) -> None:
        """Reject keys outside ``allowed``."""
        for key in self.data:
            if key not in allowed:
                raise self.error(key, f"unknown key (allowed: {', '.join(sorted(allowed))})")

    def has(self, key: str) -> bool:
        """Whether ``key`` is present."""
        return key in self.data

    def get(self, key: str, kind: type, default: Any = ..., *, positive: bool = False,
            nonnegative: bool = False) -> Any:
        """Read ``key`` checked against ``kind`` (float accepts integers)."""
        if key not in self.data:
            if default is ...:
                raise self.error(key, f"missing; expected {_TYPE_WORDS.get(kind, kind.__name__)}")
            return default
        value = self.data[key]
        if kind is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise self.error(key, f"expected a number, got {value!r}")
            value = float(value)
            if not math.isfinite(value):
                raise self.error(key, f"expected a finite number, got {value!r}")
        elif kind is int:
            if isinstance(value, bool) or not isinstance(value, int):
                raise self.error(key, f"expected an integer, got {value!r}")
        elif not isinstance(value, kind) or (kind is not bool and isinstance(value, bool)):
            raise self.error(key, f"expected {_TYPE_WORDS.get(kind, kind.__name__)}, got {value!r}")
        if positive and value <= 0:
            raise self.error(key, f"expected a positive value, got {value!r}")
        if nonnegative and value < 0:
            raise self.error(key, f"expected a non-negative value, got {value!r}")
        return value

    def numbers(self, key: str, default: Any = ..., *, length: int | None = None) -> list[float]:
        """Read an array of finite numbers."""
        values = self.get(key, list, default)
        out = []
        for i, v in enumerate(values):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise self.error(f"{key}[{i}]", f"expected a finite number, got {v!r}")
            out.append(float(v))
        if length is not None and len(out) != length:
            raise self.error(key, f"expected {length} numbers, got {len(out)}")
        return out

    def table(self, key: str, required: bool = False) -> "Table":
        """Read a sub-table (an empty one when missing, unless ``required``)."""
        value = self.get(key, dict, ... if required else {})
        return Table(value, self.source, self.field(key))

    def tables(self, key: str) -> list["Table"]:
        """Read an array of tables (``[[key]]``)."""
        values = self.get(key, list, [])
        out = []
        for i, v in enumerate(values):
            if not isinstance(v, dict):
                raise self.error(f"{key}[{i}]", "expected a table")
            out.append(Table(v, self.source, f"{self.field(key)}[{i}]"))
        return out


def load_mat_vector(path: Path, variable: str, *, length: int | None = None) -> np.ndarray:
    """Read one finite numeric vector from a MATLAB file, with one-line errors."""
    import scipy.io

    path = Path(path)
    if not path.is_file():
        raise ConfigError(path, "(file)", "file not found")
    try:
        data = scipy.io.loadmat(str(path))
    except Exception as exc:  # scipy raises several types for corrupt files
        raise ConfigError(path, "(file)", f"a readable MATLAB file ({type(exc).__name__}: {exc})") from None
    if variable not in data:
        found = sorted(k for k in data if not k.startswith("__"))
        raise ConfigError(path, variable, f"variable missing (found: {', '.join(found) or 'none'})")
    arr = np.asarray(data[variable])
    if not np.issubdtype(arr.dtype, np.number) or arr.size == 0:
        raise ConfigError(path, variable, "a non-empty numeric array")
    if np.iscomplexobj(arr):
        raise ConfigError(path, variable, "real values (found complex numbers)")
    if sum(d > 1 for d in arr.shape) > 1:
        raise ConfigError(path, variable, f"a vector (1 x n or n x 1), found a {' x '.join(map(str, arr.shape))} array")
    arr = arr.astype(float).ravel()
    if not np.all(np.isfinite(arr)):
        raise ConfigError(path, variable, "finite values (found NaN or Inf)")
    if length is not None and arr.size != length:
        raise ConfigError(path, variable, f"{length} values, found {arr.size}")
    return arr
