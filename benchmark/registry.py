"""One registry for algorithms, plants and suites.

* Algorithms: every module in :mod:`benchmark.algorithms` is imported on first use,
  and classes decorated with :func:`register_algorithm` are listed by name, so adding
  an algorithm is adding one file. Packages outside this one can register theirs
  through the entry-point group ``arb_bench.algorithms``.
* Plants: TOML files in ``plants/`` (``[plant].name``), each built by the builder it
  names (``[plant].builder``): a function of a module in :mod:`benchmark.plants`
  decorated with :func:`register_plant_builder` (modules there are imported on first
  use; other packages can register theirs through ``arb_bench.plants``).
* Suites: TOML files in ``scenarios/``.

Unknown names raise :class:`~benchmark.errors.UnknownNameError`, one line listing the
known names.
"""
from __future__ import annotations

import importlib
import pkgutil
from importlib import metadata
from pathlib import Path
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from .config import data_dir, read_toml
from .errors import UnknownNameError

if TYPE_CHECKING:  # pragma: no cover
    from .algorithms.base import Algorithm
    from .plant import Plant

__all__ = ["register_algorithm", "algorithm_names", "default_algorithm_names", "not_default_reason",
           "NOT_IN_DEFAULT_SWEEP", "algorithm_class", "make_algorithm",
           "register_plant_builder", "plant_builder_names", "plant_names", "plant_file", "load_plant",
           "suite_names", "DEFAULT_PLANT"]

_ALGORITHMS: dict[str, type] = {}
_PLANT_BUILDERS: dict[str, Callable[..., "Plant"]] = {}
_DISCOVERED = False
_PLANTS_DISCOVERED = False
DEFAULT_PLANT = "gipsa-active-suspension"
"""Plant of ``run`` when neither the suite nor ``--plant`` names one."""


def register_algorithm(cls: type) -> type:
    """Class decorator: register an :class:`~benchmark.algorithms.base.Algorithm` by its ``name``."""
    if not getattr(cls, "name", ""):
        raise TypeError(f"{cls.__qualname__} has no name")
    other = _ALGORITHMS.get(cls.name)
    if other is not None and other is not cls:
        raise TypeError(f"algorithm name '{cls.name}' registered twice ({other.__qualname__}, {cls.__qualname__})")
    _ALGORITHMS[cls.name] = cls
    return cls


def _import_modules(package, skip: str) -> None:
    """Import every public module of ``package`` but ``skip`` (their decorators register them)."""
    for mod in pkgutil.iter_modules(package.__path__):
        if not mod.name.startswith("_") and mod.name != skip:
            importlib.import_module(f"{package.__name__}.{mod.name}")


def _discover() -> None:
    global _DISCOVERED
    if _DISCOVERED:
        return
    _DISCOVERED = True
    from . import algorithms

    _import_modules(algorithms, skip="base")
    for ep in metadata.entry_points(group="arb_bench.algorithms"):
        register_algorithm(ep.load())


def algorithm_names() -> list[str]:
    """Names of every registered algorithm, ``baseline`` first."""
    _discover()
    return sorted(_ALGORITHMS, key=lambda n: (n != "baseline", n))


NOT_IN_DEFAULT_SWEEP: dict[str, str] = {
    "anbdo-fir": "waterbed demonstration: its FIR Q diverges or saturates on most active-suspension tests "
                 "(GA down to -83 dB); run it by name",
}
"""Registered algorithms left out of the default sweep, with the reason (``python -m benchmark list``
shows it). A class can also leave it with ``in_default_sweep = False`` (and ``not_default_reason``)."""


def not_default_reason(name: str) -> str:
    """Why ``name`` is not in the default sweep, or ``""`` when it is."""
    cls = algorithm_class(name)
    if name in NOT_IN_DEFAULT_SWEEP:
        return NOT_IN_DEFAULT_SWEEP[name]
    if not getattr(cls, "in_default_sweep", True):
        return str(getattr(cls, "not_default_reason", "")) or "left out of the default sweep by its class"
    return ""


def default_algorithm_names() -> list[str]:
    """Names of the algorithms of the default sweep (``run`` without ``--algorithm``, ``make run-level*``,
    ``make compare``): every registered algorithm without a :func:`not_default_reason`.

    An algorithm left out (``anbdo-fir``, the waterbed demonstration) still runs by name.
    """
    return [n for n in algorithm_names() if not not_default_reason(n)]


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


def register_plant_builder(name: str) -> Callable:
    """Function decorator: register a plant builder ``build(spec, data_dir=None, *, own_model=False)``."""

    def decorate(fn: Callable) -> Callable:
        other = _PLANT_BUILDERS.get(name)
        if other is not None and other is not fn:
            raise TypeError(f"plant builder '{name}' registered twice ({other.__qualname__}, {fn.__qualname__})")
        _PLANT_BUILDERS[name] = fn
        return fn

    return decorate


def _discover_plants() -> None:
    global _PLANTS_DISCOVERED
    if _PLANTS_DISCOVERED:
        return
    _PLANTS_DISCOVERED = True
    from . import plants

    _import_modules(plants, skip="common")
    for ep in metadata.entry_points(group="arb_bench.plants"):
        ep.load()


def plant_builder_names() -> list[str]:
    """Names of the registered plant builders."""
    _discover_plants()
    return sorted(_PLANT_BUILDERS)


def _plant_files() -> dict[str, Path]:
    out = {}
    for path in sorted(data_dir("plants").glob("*.toml")):
        name = read_toml(path).table("plant").get("name", str)
        if name in out:
            raise read_toml(path).table("plant").error("name", f"a unique plant name, '{name}' is "
                                                               f"also defined in {out[name]}")
        out[name] = path
    return out


def plant_names() -> list[str]:
    """Names of the plants defined in ``plants/``."""
    return sorted(_plant_files())


def plant_file(name: str) -> Path:
    """Definition file of the plant ``name``."""
    files = _plant_files()
    if name not in files:
        raise UnknownNameError("plant", name, files)
    return files[name]


def load_plant(name: str = DEFAULT_PLANT, data_dir_: str | None = None, *, own_model: bool = False) -> "Plant":
    """Build the plant ``name``; ``data_dir_`` points at official model files, if any.

    ``own_model=True`` builds the project's own model even when official files are set
    (builders without official files ignore both).
    """
    spec = read_toml(plant_file(name))
    builder = spec.table("plant").get("builder", str)
    _discover_plants()
    if builder not in _PLANT_BUILDERS:
        raise spec.table("plant").error("builder", f"one of {', '.join(sorted(_PLANT_BUILDERS))}, got '{builder}'")
    return _PLANT_BUILDERS[builder](spec, data_dir_, own_model=own_model)


def suite_names() -> list[str]:
    """Names of the suites in ``scenarios/``."""
    from .scenarios import suite_names as names

    return names()
