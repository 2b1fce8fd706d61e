"""Shared fixtures: where the reference vectors and external data sets live."""

from __future__ import annotations

import contextlib
import os
import subprocess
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


@pytest.fixture
def full_disk(tmp_path):
    """A 64 KiB tmpfs mounted on a fresh directory (root only), filled up but
    for a few blocks: writes on it fail with ENOSPC, as on a full disk."""
    if not (hasattr(os, "geteuid") and os.geteuid() == 0):
        pytest.skip("mounting a tmpfs needs root")
    mnt = tmp_path / "full"
    mnt.mkdir()
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mnt)],
                          capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs: {proc.stderr.strip()}")
    try:
        with contextlib.suppress(OSError), open(mnt / "ballast", "wb", buffering=0) as fh:
            while True:
                fh.write(b"\0" * 4096)
        yield mnt
    finally:
        subprocess.run(["umount", str(mnt)], check=False)
