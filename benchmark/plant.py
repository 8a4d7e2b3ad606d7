"""The plant protocol: paths, baseline controller, nominal model and noise.

A :class:`Plant` is everything the closed loop needs apart from the disturbance
scenario and the algorithm::

    y(k) = W(q^-1) sat_p(p(k)) + G(q^-1) sat_u(u(k)) + n(k)
    u(k) = -C(q^-1) y(k) + a(k)

with ``G`` the secondary (control) path, ``W`` the primary (disturbance) path,
``C`` the baseline feedback controller, ``n`` the measurement noise and ``a`` the
algorithm's contribution. ``G`` must be strictly proper (at least one sample of
delay) so that ``y(k)`` does not depend on ``u(k)``. Plants are defined by plain
TOML files in ``plants/`` and built by a named builder (see :mod:`benchmark.registry`).
"""
from __future__ import annotations

import zlib
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from .errors import ModelError
from .lti import DiscreteTF

__all__ = ["Plant", "NoiseSource", "RecordedNoise", "MovingAverageNoise", "derive_rng"]


def derive_rng(seed: int, *labels: str) -> np.random.Generator:
    """Independent, reproducible generator for ``labels`` under the root ``seed``."""
    keys = [zlib.crc32(lbl.encode()) for lbl in labels]
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=tuple(keys)))


class NoiseSource(Protocol):
    """Measurement noise added at the plant output."""

    label: str

    def sample(self, n_samples: int, seed: int, test_id: str) -> np.ndarray:
        """Return ``n_samples`` of noise for test ``test_id`` under root ``seed``."""


@dataclass(frozen=True)
class RecordedNoise:
    """A recorded noise sequence (e.g. the benchmark's ``bruitbench``), used from sample 0.

    The benchmark feeds the same record, from its first sample, to every run, so
    the seed does not change it.
    """

    record: np.ndarray = field(repr=False)
    label: str = "recorded"

    def sample(self, n_samples: int, seed: int, test_id: str) -> np.ndarray:
        if n_samples > self.record.size:
            raise ModelError(f"noise record '{self.label}' holds {self.record.size} samples, "
                             f"{n_samples} needed")
        return np.array(self.record[:n_samples], dtype=float)


@dataclass(frozen=True)
class MovingAverageNoise:
    """Gaussian MA(1) noise ``n = s * (e(k) + c e(k-1)) / sqrt(1 + c^2)`` of std ``s``."""

    std: float
    ma1: float = 0.0
    label: str = "generated"

    def sample(self, n_samples: int, seed: int, test_id: str) -> np.ndarray:
        e = derive_rng(seed, "noise", test_id).standard_normal(n_samples + 1)
        return self.std * (e[1:] + self.ma1 * e[:-1]) / np.sqrt(1.0 + self.ma1**2)


@dataclass(frozen=True)
class Plant:
    """A benchmark plant with its baseline controller.

    Parameters
    ----------
    name : str
        Registered plant name.
    fs : float
        Sampling rate in Hz.
    secondary : DiscreteTF
        Control path G (from u to y), strictly proper.
    primary : DiscreteTF
        Disturbance path W (from p to y).
    nominal : DiscreteTF
        Model of G that algorithms may use.
    controller : DiscreteTF
        Baseline feedback C, ``u = -C y``.
    noise : NoiseSource
        Measurement noise.
    input_limit, disturbance_limit : float
        Saturation levels of u and p (``inf`` for none).
    residual_bound : float
        A run whose ``|y|`` exceeds this is stopped as diverged.
    model_source : str
        Which models were used (``official:<dir>`` or ``own``), recorded with every result.
    noise_source : str
        Which noise was used, recorded with every result.
    """

    name: str
    fs: float
    secondary: DiscreteTF
    primary: DiscreteTF
    nominal: DiscreteTF
    controller: DiscreteTF
    noise: NoiseSource
    input_limit: float = np.inf
    disturbance_limit: float = np.inf
    residual_bound: float = np.inf
    model_source: str = "own"
    noise_source: str = "generated"
    description: str = ""

    def __post_init__(self):
        for label, tf in (("secondary", self.secondary), ("primary", self.primary),
                          ("nominal", self.nominal), ("controller", self.controller)):
            if abs(tf.fs - self.fs) > 1e-9 * self.fs:
                raise ModelError(f"plant {self.name}: {label} path sampled at {tf.fs} Hz, "
                                 f"plant at {self.fs} Hz")
        if self.secondary.delay < 1:
            raise ModelError(f"plant {self.name}: secondary path must be strictly proper "
                             "(at least one sample of delay)")
        for label, tf in (("secondary", self.secondary), ("primary", self.primary)):
            if not tf.is_stable:
                raise ModelError(f"plant {self.name}: {label} path is unstable "
                                 f"(largest pole modulus {np.max(np.abs(tf.poles)):.6f})")

    @property
    def dt(self) -> float:
        """Sampling period in s."""
        return 1.0 / self.fs

    def describe(self) -> dict:
        """Plain-data description recorded beside results."""
        return {
            "plant": self.name,
            "fs_hz": self.fs,
            "plant_model": self.model_source,
            "noise_source": self.noise_source,
            "secondary_order": int(2 * self.secondary.sos.shape[0]),
            "primary_order": int(2 * self.primary.sos.shape[0]),
            "input_limit": self.input_limit,
            "disturbance_limit": self.disturbance_limit,
            "residual_bound": self.residual_bound,
            "baseline_feedback": "none (C = 0)" if self.controller.is_zero else "C = R/S",
        }
