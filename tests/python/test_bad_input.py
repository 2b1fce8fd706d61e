"""The bad-input suite (tests/python/badinput.py): every case in-process, and
every category again in a subprocess, which proves that none of them crashes
the interpreter or hangs (a crash is named by the case that was running)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import badinput
import pytest

HERE = Path(__file__).resolve().parent
CASES = badinput.all_cases()


@pytest.fixture(scope="module")
def ctx():
    c = badinput.Context()
    yield c
    c.close()


@pytest.mark.parametrize("case", [c for c in CASES if not c.crash_prone], ids=lambda c: c.id)
def test_case(case, ctx):
    status, detail = badinput.run_case(case, ctx)
    assert status == "ok", f"{case.id}: {status}: {detail}"


def run_category(category: str | None, *extra: str, timeout: float = 300.0):
    """Run one category in a fresh interpreter; (return code, result rows,
    the case running when it stopped, stderr)."""
    env = dict(os.environ, PYTHONFAULTHANDLER="1")
    args = [sys.executable, str(HERE / "badinput.py"), *extra]
    if category:
        args += ["--category", category]
    proc = subprocess.run(args, capture_output=True, text=True, timeout=timeout, env=env,
                          check=False)
    rows, last = badinput.read_output(proc.stdout)
    return proc.returncode, rows, last, proc.stderr


@pytest.mark.parametrize("category", sorted(badinput.CATEGORIES))
def test_category_in_a_subprocess(category):
    rc, rows, running, stderr = run_category(category)
    assert running == "", f"the interpreter died (code {rc}) in case {running}:\n{stderr[-2000:]}"
    failed = [f"{r['case']}: {r['status']}: {r['detail']}" for r in rows if r["status"] != "ok"]
    assert not failed, "\n".join(failed)
    want = [c.id for c in CASES if c.category == category]
    assert [r["case"] for r in rows] == want
    assert rc == 0, stderr[-2000:]


def test_every_category_has_cases():
    counts = {k: sum(c.category == k for c in CASES) for k in badinput.CATEGORIES}
    assert all(n >= 10 for n in counts.values()), counts
    assert any(c.crash_prone for c in CASES)


def test_a_crash_is_caught_and_named():
    """The runner names the case that took the interpreter down."""
    rc, rows, running, stderr = run_category(None, "--crash-demo")
    assert rc != 0 and rows == []
    assert running == "demo:null-pointer"
    assert "Segmentation fault" in stderr


def test_a_hang_is_stopped_and_named():
    rc, rows, running, stderr = run_category(None, "--hang-demo", "--timeout", "2")
    assert rc != 0 and rows == []
    assert running == "demo:sleep"
    assert "Timeout" in stderr
