"""The committed stubs of the compiled module are those pybind11-stubgen makes now."""

import subprocess
import sys
from pathlib import Path

import pytest

import rpdhmm

STUB = Path(__file__).resolve().parents[2] / "python" / "rpdhmm" / "_core.pyi"


def _normalise(text: str) -> list[str]:
    # has_cholmod depends on the build, not on the interface.
    return [ln for ln in text.splitlines() if not ln.startswith("has_cholmod")]


def test_core_stubs_are_current(tmp_path):
    pytest.importorskip("pybind11_stubgen")
    subprocess.run([sys.executable, "-m", "pybind11_stubgen", "rpdhmm._core", "-o",
                    str(tmp_path)], check=True, capture_output=True)
    fresh = (tmp_path / "rpdhmm" / "_core.pyi").read_text()
    assert _normalise(fresh) == _normalise(STUB.read_text()), (
        "python/rpdhmm/_core.pyi is stale: run scripts/stubs.sh")


def test_the_package_is_typed():
    assert (Path(rpdhmm.__file__).parent / "py.typed").exists()
