"""docs/frames.md: its side-specific-verb script runs and prints what the page says."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

DOC = Path(__file__).resolve().parents[2] / "docs" / "frames.md"


def _blocks(kind: str) -> list[str]:
    return re.findall(rf"```{kind}\n(.*?)```", DOC.read_text(encoding="utf-8"), flags=re.S)


def test_the_side_specific_script_prints_what_the_page_shows():
    script = next(b for b in _blocks("python") if "def left_of_box" in b)
    (expected,) = _blocks("text")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == expected


def test_the_page_shows_its_picture():
    text = DOC.read_text(encoding="utf-8")
    assert "](frames.png)" in text
    assert (DOC.parent / "frames.png").stat().st_size < 200_000
