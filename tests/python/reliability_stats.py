"""Counts of inputs tried by the property and fuzz tests, for the reliability
report (tools/reliability_report.py).

When ``RPDHMM_RELIABILITY_STATS`` names a file, every :class:`Counter` appends
one JSON line ``{"suite", "name", "inputs", "seconds", ...}`` to it when the
test ends; otherwise nothing is written.
"""

from __future__ import annotations

import json
import os
import time
from typing import Any


class Counter:
    """Counts calls of a test body (one per generated input)."""

    def __init__(self, suite: str, name: str) -> None:
        self.suite, self.name = suite, name
        self.inputs = 0
        self.extra: dict[str, Any] = {}
        self._t0 = time.perf_counter()

    def tick(self) -> None:
        self.inputs += 1

    def write(self) -> None:
        path = os.environ.get("RPDHMM_RELIABILITY_STATS")
        if not path:
            return
        row = {"suite": self.suite, "name": self.name, "inputs": self.inputs,
               "seconds": round(time.perf_counter() - self._t0, 3), **self.extra}
        with open(path, "a", encoding="utf-8") as fh:
            fh.write(json.dumps(row) + "\n")
