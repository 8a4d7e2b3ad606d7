"""Shared pytest fixtures.

The official GIPSA benchmark files are all-rights-reserved data: tests load them
from ``ARB_GIPSA_DIR`` (default: ``../shared/data/gipsa-active-suspension`` beside the
repository) and skip, with the reason, when they are absent. Under CI (``CI=true``)
the files must be there, so a missing folder fails instead of skipping.
"""
from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DEFAULT_GIPSA_DIR = REPO.parent / "shared" / "data" / "gipsa-active-suspension"


def official_dir() -> Path | None:
    """Return the official-model folder when it holds the model files, else None."""
    path = Path(os.environ.get("ARB_GIPSA_DIR", DEFAULT_GIPSA_DIR))
    return path if (path / "model_sec.mat").is_file() else None


@pytest.fixture(scope="session")
def gipsa_dir() -> Path:
    """Folder of the official GIPSA files; skips (fails under CI) when absent."""
    path = official_dir()
    if path is None:
        reason = ("official GIPSA model files not found: set ARB_GIPSA_DIR to the folder "
                  "holding model_sec.mat, model_prim.mat and bruitbench.mat")
        if os.environ.get("CI"):
            pytest.fail(reason)
        pytest.skip(reason)
    return path
