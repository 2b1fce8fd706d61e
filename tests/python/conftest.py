"""Shared fixtures: where the reference vectors and external data sets live."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
SHARED = Path(os.environ.get("RPDHMM_SHARED", REPO.parent / "shared"))


def _shared_dir(name: str) -> Path:
    path = SHARED / name
    if not path.is_dir():
        pytest.skip(f"{path} is absent (set RPDHMM_SHARED to the shared folder)")
    return path


@pytest.fixture(scope="session")
def vectors_dir() -> Path:
    """../shared/vectors: reference inputs/outputs from an independent implementation."""
    return _shared_dir("vectors")


@pytest.fixture(scope="session")
def shared_data_dir() -> Path:
    """../shared/data: demonstration data recorded by others (never copied here)."""
    return _shared_dir("data")


@pytest.fixture()
def rng() -> np.random.Generator:
    return np.random.default_rng(20110925)
