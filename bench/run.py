"""Run the benchmarks of rpdhmm and rewrite bench/RESULTS.md.

    python bench/run.py                  # every benchmark
    python bench/run.py --only generator # one benchmark; the other sections are kept
    python bench/run.py --quick          # short sizes, fewer repeats

Each benchmark is a module ``bench_<name>.py`` beside this file exposing
``run(quick: bool) -> str``, a markdown section. Peers run in the same process
and the same run as rpdhmm, and every figure is reported with its ratio to the
peer. BLAS and OpenMP pools are pinned to one thread (threadpoolctl and the
usual environment variables) so that neither side is oversubscribed.
"""

from __future__ import annotations

import os

# Pin thread pools before NumPy or SciPy load their BLAS.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import datetime  # noqa: E402
import importlib  # noqa: E402
import platform  # noqa: E402
import re  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "RESULTS.md"

#: Every benchmark of the project, in the order of RESULTS.md.
BENCHMARKS = ["generator", "constraints", "hmm", "learner", "ik", "sim", "scale", "baselines"]


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _compiler() -> str:
    for cxx in (os.environ.get("CXX"), "c++", "g++", "clang++"):
        if not cxx:
            continue
        try:
            out = subprocess.run([cxx, "--version"], capture_output=True, text=True, timeout=10)
        except (OSError, subprocess.SubprocessError):
            continue
        if out.returncode == 0 and out.stdout:
            return out.stdout.splitlines()[0]
    return "unknown"


def machine_header() -> str:
    import numpy
    import scipy

    import rpdhmm

    try:
        load = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        load = "n/a"
    lines = [
        "# rpdhmm benchmark results",
        "",
        "Written by `python bench/run.py`; do not edit by hand. Times are medians of",
        "repeated calls in one process; peers ran beside rpdhmm in the same run. BLAS",
        "and OpenMP thread pools pinned to 1 thread (threadpoolctl and",
        "OPENBLAS/OMP/MKL_NUM_THREADS=1) for rpdhmm and its peers alike.",
        "",
        f"- Date: {datetime.datetime.now().strftime('%Y-%m-%d %H:%M')}",
        f"- CPU: {_cpu_model()}, {os.cpu_count()} logical cores; load average at start {load}",
        f"- OS: {platform.platform()}",
        f"- Compiler (c++ on PATH): {_compiler()}",
        f"- Python {platform.python_version()}, NumPy {numpy.__version__}, "
        f"SciPy {scipy.__version__}, rpdhmm {rpdhmm.__version__}",
        "",
    ]
    return "\n".join(lines)


def _markers(name: str) -> tuple[str, str]:
    return f"<!-- bench:{name}:begin -->", f"<!-- bench:{name}:end -->"


def _existing_sections(text: str) -> dict[str, str]:
    sections = {}
    for name in BENCHMARKS:
        begin, end = _markers(name)
        m = re.search(re.escape(begin) + r"\n(.*?)\n" + re.escape(end), text, re.S)
        if m:
            sections[name] = m.group(1)
    return sections


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=BENCHMARKS, help="run one benchmark only")
    parser.add_argument("--quick", action="store_true", help="short sizes, fewer repeats")
    parser.add_argument("--output", type=Path, default=RESULTS, help="markdown file to rewrite")
    args = parser.parse_args(argv)

    from threadpoolctl import threadpool_limits

    sys.path.insert(0, str(HERE))
    header = machine_header()
    sections = _existing_sections(args.output.read_text()) if args.output.exists() else {}
    names = [args.only] if args.only else BENCHMARKS
    with threadpool_limits(limits=1):
        for name in names:
            print(f"== {name}", flush=True)
            module = importlib.import_module(f"bench_{name}")
            sections[name] = module.run(args.quick).strip()
            print(sections[name], flush=True)

    body = [header]
    for name in BENCHMARKS:
        if name in sections:
            begin, end = _markers(name)
            body += [begin, sections[name], end, ""]
    args.output.write_text("\n".join(body))
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
