"""One registry for algorithms, plants and suites.

* Algorithms: every module in :mod:`benchmark.algorithms` is imported on first use,
  and classes decorated with :func:`register_algorithm` are listed by name, so adding
  an algorithm is adding one file. Packages outside this one can register theirs
  through the entry-point group ``arb_bench.algorithms``.
* Plants: TOML files in ``plants/`` (``[plant].name``), built by a named builder.
* Suites: TOML files in ``scenarios/``.

Unknown names raise :class:`~benchmark.errors.UnknownNameError`, one line listing the
known names.
"""
from __future__ import annotations

import importlib
import pkgutil
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .config import data_dir, read_toml
from .errors import UnknownNameError

if TYPE_CHECKING:  # pragma: no cover
    from .algorithms.base import Algorithm
    from .plant import Plant

__all__ = ["register_algorithm", "algorithm_names", "algorithm_class", "make_algorithm",
           "plant_names", "load_plant", "suite_names", "DEFAULT_PLANT", "PLANT_BUILDERS"]

_ALGORITHMS: dict[str, type] = {}
_DISCOVERED = False
DEFAULT_PLANT = "gipsa-active-suspension"


def register_algorithm(cls: type) -> type:
    """Class decorator: register an :class:`~benchmark.algorithms.base.Algorithm` by its ``name``."""
    if not getattr(cls, "name", ""):
        raise TypeError(f"{cls.__qualname__} has no name")
    other = _ALGORITHMS.get(cls.name)
    if other is not None and other is not cls:
        raise TypeError(f"algorithm name '{cls.name}' registered twice ({other.__qualname__}, {cls.__qualname__})")
    _ALGORITHMS[cls.name] = cls
    return cls


def _discover() -> None:
    global _DISCOVERED
    if _DISCOVERED:
        return
    _DISCOVERED = True
    from . import algorithms

    for mod in pkgutil.iter_modules(algorithms.__path__):
        if not mod.name.startswith("_") and mod.name != "base":
            importlib.import_module(f"{algorithms.__name__}.{mod.name}")
    for ep in metadata.entry_points(group="arb_bench.algorithms"):
        register_algorithm(ep.load())


def algorithm_names() -> list[str]:
    """Names of every registered algorithm, ``baseline`` first."""
    _discover()
    return sorted(_ALGORITHMS, key=lambda n: (n != "baseline", n))


def algorithm_class(name: str) -> type["Algorithm"]:
    """The class registered as ``name``."""
    _discover()
    try:
        return _ALGORITHMS[name]
    except KeyError:
        raise UnknownNameError("algorithm", name, algorithm_names()) from None


def make_algorithm(name: str, **params: Any) -> "Algorithm":
    """Instantiate the algorithm ``name`` with parameter overrides."""
    return algorithm_class(name)(**params)


def _plant_files() -> dict[str, Path]:
    out = {}
    for path in sorted(data_dir("plants").glob("*.toml")):
        name = read_toml(path).table("plant").get("name", str)
        out[name] = path
    return out


def plant_names() -> list[str]:
    """Names of the plants defined in ``plants/``."""
    return sorted(_plant_files())


def _gipsa_builder(spec, data, own_model=False):
    from .gipsa import build_gipsa

    return build_gipsa(spec, data, own_model=own_model)


PLANT_BUILDERS = {"gipsa": _gipsa_builder}
"""Builder name (``[plant].builder`` in a plant file) -> function(spec, data_dir, own_model=False) -> Plant."""


def load_plant(name: str = DEFAULT_PLANT, data_dir_: str | None = None, *, own_model: bool = False) -> "Plant":
    """Build the plant ``name``; ``data_dir_`` points at official model files, if any.

    ``own_model=True`` builds the project's own model even when official files are set.
    """
    files = _plant_files()
    if name not in files:
        raise UnknownNameError("plant", name, files)
    spec = read_toml(files[name])
    builder = spec.table("plant").get("builder", str)
    if builder not in PLANT_BUILDERS:
        raise spec.table("plant").error("builder", f"one of {', '.join(PLANT_BUILDERS)}, got '{builder}'")
    return PLANT_BUILDERS[builder](spec, data_dir_, own_model=own_model)


def suite_names() -> list[str]:
    """Names of the suites in ``scenarios/``."""
    from .scenarios import suite_names as names

    return names()
