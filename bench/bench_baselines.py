"""The baseline tables of docs/baselines.md: how long the whole command takes.

``python -m rpdhmm.experiments baselines --data DIR`` with its default job
count (one process per core): the 2-D table (the external data sets and the
demonstrator) and the 3-D RoboTasks table below it. Goal: at most 90 s on
2 cores. The command runs in a subprocess; reported are its wall time, the
CPU time of it and its workers, the load average before and after, and the
times the two tables print themselves. Without the shared data folder
(``$RPDHMM_SHARED/data`` or ``../shared/data``) the section says so and
times nothing.

Run: ``python bench/bench_baselines.py [--quick]`` (``--quick``: tp_hmm_reg
alone, no demonstrator rows) or through ``bench/run.py``.
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import subprocess
import sys
import time
from pathlib import Path

import _setup  # noqa: F401  (one BLAS thread; the source checkout when not installed)

NAME = "baselines"
#: The goal for the whole command on 2 cores, seconds.
GOAL_SECONDS = 90.0


def _cpu_of_children() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def run(quick: bool = False) -> str:
    import rpdhmm
    from rpdhmm.experiments.harness import default_data_dir

    title = "## Baseline tables (`python -m rpdhmm.experiments baselines --data DIR`)"
    data = default_data_dir()
    if data is None:
        text = (f"{title}\n\n- Not run: no shared data folder ($RPDHMM_SHARED/data or "
                "../shared/data).")
        print(text)
        return text
    args = ["baselines", "--data", str(data)]
    if quick:
        args += ["--sets", "tp_hmm_reg", "--no-demonstrator"]
    env = dict(os.environ)
    package_root = str(Path(rpdhmm.__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join(p for p in (package_root, env.get("PYTHONPATH")) if p)
    load_before, cpu0, t0 = _load(), _cpu_of_children(), time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "rpdhmm.experiments", *args], env=env,
                         capture_output=True, text=True, check=True).stdout
    wall, cpu = time.perf_counter() - t0, _cpu_of_children() - cpu0
    printed = re.findall(r"Seed \d+; ([0-9.]+) s", out)
    tables = ("the 2-D rows done after {} s, the whole table {} s" if len(printed) == 2
              else "the table {} s")
    lines = [
        title,
        "",
        f"`{' '.join(['python -m rpdhmm.experiments', *args]).replace(str(data), 'DIR')}`, "
        f"default jobs ({os.cpu_count()} cores).",
        "",
        "| wall (s) | CPU, all processes (s) | goal (s) | printed by the tables |",
        "|---:|---:|---:|---|",
        f"| {wall:.1f} | {cpu:.1f} | {'— (quick)' if quick else f'{GOAL_SECONDS:.0f}'} | "
        f"{tables.format(*printed)} |",
        "",
        f"- Load average before: {load_before}; after: {_load()}.",
    ]
    text = "\n".join(lines)
    print(text)
    return text


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tp_hmm_reg alone, no demonstrator")
    args = ap.parse_args(argv)
    run(args.quick)
    return 0


if __name__ == "__main__":
    sys.exit(main())
