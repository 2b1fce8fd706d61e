"""Run the reliability suites and write docs/reliability.md from what they report.

    python tools/reliability_report.py                 # everything, writes the doc
    python tools/reliability_report.py --no-sanitizer  # skip the ASan/UBSan build
    python tools/reliability_report.py --output -      # print instead of writing

What it runs, each in a fresh process:

1. the bad-input suite (tests/python/badinput.py), one subprocess per
   category, counting cases, passes, crashes (the interpreter died) and hangs;
2. pytest on the property, fuzz, thread and numerical-edge tests, with
   ``RPDHMM_RELIABILITY_STATS`` set so that they record the inputs they tried;
3. scripts/sanitize.sh (the C++ tests under AddressSanitizer and
   UndefinedBehaviorSanitizer), counting tests and sanitizer reports;
4. a few measurements of the numerical edges (a million frames, coordinates
   in the millions, nearly singular covariances).

Every figure in the document comes from these runs.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TESTS = REPO / "tests" / "python"
sys.path.insert(0, str(TESTS))


def _env(**extra: str) -> dict[str, str]:
    env = dict(os.environ, PYTHONFAULTHANDLER="1", **extra)
    return env


# --------------------------------------------------------------------------- 1. bad input


def run_bad_input() -> dict:
    import badinput

    out = {}
    for category, what in badinput.CATEGORIES.items():
        t0 = time.perf_counter()
        proc = subprocess.run(
            [sys.executable, str(TESTS / "badinput.py"), "--category", category, "--timeout",
             "60"], capture_output=True, text=True, env=_env(), timeout=1200, check=False)
        rows, running = badinput.read_output(proc.stdout)
        statuses = collections.Counter(r["status"] for r in rows)
        kinds = collections.Counter(r["kind"] for r in rows)
        expected = sum(c.category == category for c in badinput.all_cases())
        hang = running and "Timeout" in proc.stderr
        out[category] = {
            "what": what,
            "cases": expected,
            "run": len(rows),
            "ok": statuses.get("ok", 0),
            "failed": {k: v for k, v in statuses.items() if k != "ok"},
            "kinds": dict(kinds),
            "crashes": 1 if running and not hang else 0,
            "hangs": 1 if hang else 0,
            "stopped_in": running,
            "crash_prone": sum(c.category == category and c.crash_prone
                               for c in badinput.all_cases()),
            "seconds": round(time.perf_counter() - t0, 1),
            "returncode": proc.returncode,
            "examples": _examples(rows),
        }
    return out


def _examples(rows: list[dict]) -> list[tuple[str, str]]:
    """A few refusals, to show what the messages look like."""
    picked = []
    for r in rows:
        if r["kind"] in ("raises", "exits") and r["status"] == "ok" and len(picked) < 2:
            msg = re.sub(r"/tmp/[^ ]*?/case\d+/", "<dir>/", r["detail"])
            picked.append((r["case"], msg))
    return picked


# --------------------------------------------------------------------------- 2. pytest suites

SUITES = {
    "properties": "test_properties.py",
    "fuzz": "test_fuzz_loaders.py",
    "threads": "test_threads.py",
    "edges": "test_numerical_edges.py",
    "bad-input (pytest)": "test_bad_input.py",
    "atomic writes": "test_atomic_writes.py",
    "model file": "test_model_file.py",
    "command line": "test_cli.py",
}


def run_pytest_suites() -> tuple[dict, list[dict]]:
    results = {}
    with tempfile.TemporaryDirectory() as d:
        stats = Path(d) / "stats.jsonl"
        for name, file in SUITES.items():
            xml = Path(d) / f"{file}.xml"
            t0 = time.perf_counter()
            proc = subprocess.run(
                [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                 f"--junitxml={xml}", str(TESTS / file)],
                capture_output=True, text=True, cwd=REPO, timeout=3600, check=False,
                env=_env(RPDHMM_RELIABILITY_STATS=str(stats)))
            results[name] = {"file": f"tests/python/{file}", "returncode": proc.returncode,
                             "seconds": round(time.perf_counter() - t0, 1), **_junit(xml)}
            if proc.returncode not in (0, 5):
                results[name]["tail"] = proc.stdout[-3000:]
        rows = [json.loads(line) for line in stats.read_text().splitlines()] if stats.exists() \
            else []
    return results, rows


def _junit(path: Path) -> dict:
    if not path.exists():
        return {"tests": 0, "failures": 0, "errors": 0, "skipped": 0}
    import xml.etree.ElementTree as ET

    suite = ET.parse(path).getroot()
    suite = suite.find("testsuite") if suite.tag == "testsuites" else suite
    return {k: int(suite.get(k, 0)) for k in ("tests", "failures", "errors", "skipped")}


# --------------------------------------------------------------------------- 3. sanitizers

_ASAN = re.compile(r"ERROR: (AddressSanitizer|LeakSanitizer)")
_UBSAN = re.compile(r"runtime error:")


def run_sanitizers(build_dir: Path) -> dict:
    fresh = not (build_dir / "CMakeCache.txt").exists()
    t0 = time.perf_counter()
    proc = subprocess.run(["bash", str(REPO / "scripts" / "sanitize.sh"), str(build_dir)],
                          capture_output=True, text=True, cwd=REPO, timeout=7200, check=False,
                          env=_env())
    text = proc.stdout + proc.stderr
    # "100% tests passed out of 85" or "98% tests passed, 2 tests failed out of 85"
    m = re.search(r"(\d+)% tests passed(?:, (\d+) tests? failed)? out of (\d+)", text)
    total = int(m.group(3)) if m else 0
    failed = int(m.group(2) or 0) if m else None
    seconds = round(time.perf_counter() - t0, 1)
    return {
        "returncode": proc.returncode,
        "seconds": seconds,
        "fuzz": run_cpp_fuzz(build_dir) if proc.returncode == 0 else [],
        "fresh": fresh,
        "tests": total,
        "failed": failed,
        "asan_reports": len(_ASAN.findall(text)),
        "ubsan_reports": len(_UBSAN.findall(text)),
        "tail": "" if proc.returncode == 0 else text[-3000:],
    }


_FUZZ = re.compile(r"fuzz (\w+): (\d+) inputs, (\d+) calls \((\d+) returned, (\d+) refused\) "
                   r"in ([\d.]+) s, seed (\d+)")


def run_cpp_fuzz(build_dir: Path) -> list[dict]:
    """The seeded C++ fuzz driver (tests/cpp/test_fuzz.cpp) of the sanitizer
    build, run once more to read what it reports per target (ctest keeps the
    output of passing tests to itself)."""
    exe = build_dir / "tests" / "cpp" / "test_fuzz"
    if not exe.exists():
        return []
    proc = subprocess.run([str(exe)], capture_output=True, text=True, timeout=600, check=False,
                          env=_env())
    return [{"target": m.group(1), "inputs": int(m.group(2)), "calls": int(m.group(3)),
             "returned": int(m.group(4)), "refused": int(m.group(5)),
             "seconds": float(m.group(6)), "seed": int(m.group(7)),
             "passed": proc.returncode == 0}
            for m in _FUZZ.finditer(proc.stdout + proc.stderr)]


# --------------------------------------------------------------------------- 4. numerical edges


def measure_edges() -> dict:
    import numpy as np

    import rpdhmm
    from rpdhmm.experiments.demonstrator import make_experiment

    out = {}
    F = 1_000_000
    sm = np.array([[5e5, -3e5, 0, 0, 0, 0], [5e5 + 10, -3e5, 0, 0, 0, 0]])
    sp = np.tile(np.r_[1.0, 1.0, 100.0, 100.0, 1000.0, 1000.0], (2, 1))
    q = np.repeat([0, 1], F // 2)
    t0 = time.perf_counter()
    x = rpdhmm.mlpg_states(sm, sp, q)
    out["million_generate_s"] = time.perf_counter() - t0
    out["million_finite"] = bool(np.all(np.isfinite(x)))
    out["million_error"] = float(max(np.abs(x[1000] - sm[0, :2]).max(),
                                     np.abs(x[-1000] - sm[1, :2]).max()))
    hmm = rpdhmm.LeftToRightHMM.from_params(sm, 1.0 / sp, [[0.999999, 1e-6], [0.0, 1.0]],
                                            covariance_type="diag")
    xi = rpdhmm.features(x)
    t0 = time.perf_counter()
    ll = hmm.score_sequences(xi)
    out["million_score_s"] = time.perf_counter() - t0
    out["million_score_finite"] = bool(np.isfinite(ll[0]))

    experiment = make_experiment(seed=0)
    demos = [d for d in experiment.training(3) if d.verb == "place-on"]
    models, _ = rpdhmm.learn(demos, config=rpdhmm.LearnerConfig(state_counts=(6,),
                                                                search_states=6),
                             executor="serial")
    model = rpdhmm.Model(models)

    def scene(o):
        return rpdhmm.Scene({"cup": [250.0 + o, 60.0 + o], "box": [110.0 + o, 75.0 + o]},
                            [160.0 + o, 120.0 + o])

    base = model.generate(scene(0.0), "place-on", "cup", "box").trajectory
    out["offsets"] = {}
    for off in (1e3, 1e6, 1e7, 1e9):
        g = model.generate(scene(off), "place-on", "cup", "box").trajectory
        out["offsets"][off] = float(np.abs(g - off - base).max())

    r = np.linalg.qr(np.random.default_rng(0).normal(size=(6, 6)))[0]
    out["conditions"] = {}
    for cond in (1e6, 1e10, 1e13, 1e17):
        c = r @ np.diag(np.r_[1.0, 1.0 / cond, 1.0, 1.0, 1.0, 1.0]) @ r.T
        c = 0.5 * (c + c.T)
        row = {}
        try:
            p = rpdhmm.precisions_from_covariances(c[None])[0]
            row["inverse"] = f"residual {np.abs(p @ c - np.eye(6)).max():.1e}"
        except ValueError:
            row["inverse"] = "refused (not positive definite)"
        try:
            h = rpdhmm.LeftToRightHMM.from_params(np.zeros((1, 6)), c[None], [[1.0]])
            h.score(np.random.default_rng(1).normal(size=(5, 6)))
            row["hmm"] = "scores (finite)"
        except ValueError:
            row["hmm"] = "refused (not positive definite)"
        try:
            gi = rpdhmm.generation_input(np.zeros((2, 6)), np.stack([c, c]), [5, 5], "C3",
                                         [0.0, 0.0])
            rpdhmm.mlpg_states(gi.means, gi.precisions, gi.state_index)
            row["generate"] = "generates (finite)"
        except ValueError as err:
            row["generate"] = ("refused (singular system)" if "singular" in str(err)
                               else "refused (not positive definite)")
        out["conditions"][cond] = row
    out["static"] = {}
    for static in (1e-6, 1e-10, 1e-14, 1e-300):
        prec = np.tile(np.r_[static, static, 1.0, 1.0, 1.0, 1.0], (50, 1))
        try:
            ok = bool(np.all(np.isfinite(rpdhmm.mlpg(np.zeros((50, 6)), prec))))
            out["static"][static] = "generates (finite)" if ok else "NaN"
        except ValueError as err:
            out["static"][static] = ("refused (singular system)" if "singular" in str(err)
                                     else "refused")
    return out


# --------------------------------------------------------------------------- the document


def _fmt_s(v: float) -> str:
    return f"{v:.2f} s" if v < 10 else f"{v:.0f} s"


def render(bad: dict, suites: dict, stats: list[dict], san: dict | None, edges: dict,
           seconds: float) -> str:
    L: list[str] = []
    add = L.append
    total_cases = sum(v["cases"] for v in bad.values())
    crashes = sum(v["crashes"] for v in bad.values())
    hangs = sum(v["hangs"] for v in bad.values())
    bad_ok = sum(v["ok"] for v in bad.values())
    fuzz = [r for r in stats if r["suite"] == "fuzz"]
    props = [r for r in stats if r["suite"] == "properties"]
    add("# Reliability")
    add("")
    add("How rpdhmm behaves on bad input, damaged files, threads and numerical edges, and "
        "how that is checked. This page is written by `python tools/reliability_report.py` "
        "from the runs it makes; run it again to refresh every figure.")
    add("")
    add("## Summary")
    add("")
    add(f"- Bad-input cases: {total_cases} in {len(bad)} categories; {bad_ok} behave as "
        f"documented; interpreter crashes: {crashes}; hangs: {hangs}.")
    if fuzz:
        add(f"- Fuzzing: {sum(r['inputs'] for r in fuzz)} mutated files through "
            f"{len(fuzz)} loaders in {sum(r['seconds'] for r in fuzz):.1f} s; undocumented "
            f"exceptions: {suites['fuzz']['failures'] + suites['fuzz']['errors']}.")
    if props:
        add(f"- Property tests: {sum(r['inputs'] for r in props)} generated inputs over "
            f"{len(props)} properties; failures: "
            f"{suites['properties']['failures'] + suites['properties']['errors']}.")
    if san is not None:
        add(f"- C++ tests under AddressSanitizer + UndefinedBehaviorSanitizer: {san['tests']} "
            f"tests, {san['failed']} failed; sanitizer findings: "
            f"{san['asan_reports'] + san['ubsan_reports']} "
            f"(ASan/LSan {san['asan_reports']}, UBSan {san['ubsan_reports']}).")
    else:
        add("- C++ sanitizer run: not run this time (`--no-sanitizer`).")
    add(f"- Report run on {platform.system()} {platform.machine()}, Python "
        f"{platform.python_version()}, {os.cpu_count()} cores, in {seconds:.0f} s.")
    add("")
    add("## The contract")
    add("")
    add("- Bad arguments raise `ValueError` or `TypeError` (bad value or shape; not an "
        "array of numbers). Data objects and dataset files raise `rpdhmm.DataError` (a "
        "`ValueError`; `DataTypeError` is also a `TypeError`), model files "
        "`rpdhmm.ModelFormatError` (a `ValueError`), HMM `.npz` files `ValueError`; a file "
        "that is not there `FileNotFoundError`. The message names the function, the "
        "argument or the file and field, what was expected and what came.")
    add("- Nothing crashes the interpreter or hangs: the compiled kernels check their "
        "input (sizes, finiteness, index ranges, overflowing sums) and throw; internal "
        "invariants are assertions, which the sanitizer build keeps on.")
    add("- Arrays in any layout (Fortran order, strides, negative strides, read-only, "
        "byte-swapped, integer or float32 dtype) give exactly the result of the C-ordered "
        "float64 array: they are converted on entry.")
    add("- Loaders read regular files only, of at most `rpdhmm.limits.MAX_INPUT_BYTES`: a "
        "FIFO, a device, a socket or a directory is refused without waiting or reading, "
        "and a symbolic link that leads out of a dataset is refused. A key written twice "
        "in any JSON object is refused with its path; numbers in CSV files and arguments "
        "are ASCII digits only. Generation length, sampled positions, `resample` sizes and "
        "the coordinates learning accepts are bounded by the documented limits of "
        "`rpdhmm.limits`, checked before anything is allocated "
        "([docs/dataset_format.md](dataset_format.md)).")
    add("- Every writer writes a temporary file in the target's directory, flushes it to "
        "disk and renames it over the target (`save_dataset` does the same with a "
        "directory): a reader sees the old file or the new one, never half of one, and a "
        "failed write leaves no temporary file. Writers: `Model.save`, "
        "`LeftToRightHMM.save`, `save_dataset`, `save_scene`, `save_ground_truth`, "
        "`write_trajectory_csv`, `robot.save_calibration`, `robot.save_trajectory_csv`, "
        "`robot.save_trajectory_npz`, `plotting.save` (every figure, e.g. "
        "`plotting.plot_joints` / `plot_tool_path`).")
    add("- What the target is decides how it is written, as with other Unix tools: a "
        "replaced file keeps its permission bits (and owner and group where allowed); a "
        "symbolic link is written through (the file it points to is replaced or created, "
        "the link stays); a character device or a FIFO is written in place, never renamed "
        "over; a directory, a socket, a block device and an existing file that is not "
        "writable are refused. Errors name the file the caller gave, never the temporary "
        "file. A directory of `save_dataset` is swapped in one step "
        "(`renameat2(RENAME_EXCHANGE)`; elsewhere two renames, and the next load or save "
        "restores a leftover `.old`), so a kill at any point leaves the old data set or the "
        "new one. Hidden temporary files of killed writers are removed by the next write "
        "into the directory once they are an hour old.")
    add("- Command line: `-` is standard output for the text outputs (`generate -o`, "
        "`train -o`, `evaluate --json`, `execute -o`) and refused for figures, `.npz` "
        "files and directories; every output file is replaced, only `simulate`'s data "
        "sets need `--force`; a closed standard output ends the run quietly with status "
        "141; output never fails on the terminal's encoding.")
    add("- Kernels release the GIL and keep no shared state: calls from several threads "
        "give the results of serial calls, bit for bit.")
    add("")
    add("## Bad-input suite")
    add("")
    add("`tests/python/badinput.py` registers the cases; `tests/python/test_bad_input.py` "
        "runs each one as a test and every category again in a fresh interpreter, with a "
        "per-case timeout, so that a crash or a hang is caught and the case named. "
        "`python tests/python/badinput.py --category model-file` runs one category by "
        "hand. A case passes when it raises the documented exception with a message "
        "containing the argument, field or file it is about (`raises`), returns exactly "
        "the C-ordered result (`same`), works and passes its check (`works`), or, for "
        "the command line, exits with status 2 and one line on stderr that names the "
        "problem, with no traceback, nothing on stdout and no file created, changed or "
        "removed (`exits`).")
    add("")
    add("| category | what | cases | raises / same / works / exits | pass | crashes | hangs | "
        "crash-prone before the fixes | time |")
    add("|---|---|---:|---|---:|---:|---:|---:|---:|")
    for cat, v in bad.items():
        k = v["kinds"]
        add(f"| `{cat}` | {v['what']} | {v['cases']} | {k.get('raises', 0)} / "
            f"{k.get('same', 0)} / {k.get('works', 0)} / {k.get('exits', 0)} | {v['ok']} | "
            f"{v['crashes']} | "
            f"{v['hangs']} | {v['crash_prone']} | {_fmt_s(v['seconds'])} |")
    add(f"| **total** | | **{total_cases}** | | **{bad_ok}** | **{crashes}** | **{hangs}** | "
        f"**{sum(v['crash_prone'] for v in bad.values())}** | |")
    add("")
    failed = {c: v["failed"] for c, v in bad.items() if v["failed"] or v["stopped_in"]}
    if failed:
        add(f"Failing categories: {failed}.")
        add("")
    add("Crash-prone cases are the ones that took the interpreter down before the fixes "
        "below; they run only in the subprocess. The `cli` category calls "
        "`rpdhmm.cli.main(argv)` in the process (two cases go through `python -m rpdhmm`) "
        "on small input files written once: a model of three verbs built from one HMM "
        "(no learning), a scene, a trajectory, a two-demonstration dataset and a "
        "calibration; a few `works` cases show that every subcommand runs on them. "
        "`tests/python/test_cli.py` runs the subcommands end to end on the simulated "
        "data.")
    add("")
    add("The `signals` category starts `rpdhmm train` and `rpdhmm demo` (with the process "
        "pool and in one process) and two scripts of the library's pool in their own "
        "session, waits until they work, sends SIGINT (to the command or its process "
        "group, as Ctrl-C does), SIGTERM or SIGKILL, and checks within bounded times that "
        "the command ended as documented (130 \"interrupted\", 143 \"terminated\", no "
        "traceback), that no process of its session survives (workers of a killed parent "
        "end by the parent-death signal or their watchdog) and that it wrote no file.")
    add("")
    add("Refusals as they read:")
    add("")
    for cat in ("api-values", "model-file", "dataset-file", "cli"):
        for case, msg in bad[cat]["examples"][:1]:
            add(f"- `{case}`: `{msg}`")
    add("")
    add("## Fuzzing the loaders")
    add("")
    add("`tests/python/test_fuzz_loaders.py` (hypothesis) starts from valid files written "
        "by the library and mutates them: structurally (any JSON value anywhere replaced "
        "by any JSON value, including NaN, infinities, 2^63 and 10^400, keys deleted or "
        "written twice) and as bytes (truncated, bits flipped, bytes inserted, deleted or "
        "repeated). A loader must accept the file or refuse it with its documented "
        "exception within the 5 s deadline; the model target also generates from every "
        "model that loads. In CI the inputs are derandomized and bounded by "
        "`RPDHMM_FUZZ_EXAMPLES` (default 150 per loader); "
        "`RPDHMM_FUZZ_EXAMPLES=5000 RPDHMM_FUZZ_RANDOM=1 pytest "
        "tests/python/test_fuzz_loaders.py` runs a longer random campaign.")
    add("")
    add("| loader | inputs | accepted | refused (exception: count) | time |")
    add("|---|---:|---:|---|---:|")
    for r in fuzz:
        o = dict(r.get("outcomes", {}))
        acc = o.pop("accepted", 0)
        refused = ", ".join(f"{k}: {v}" for k, v in o.items()) or "-"
        add(f"| {r['name']} | {r['inputs']} | {acc} | {refused} | {r['seconds']:.1f} s |")
    add("")
    add("## Property tests")
    add("")
    add("`tests/python/test_properties.py` (hypothesis, derandomized): random windows, "
        "dimensions (m = 1-3), lengths and full or diagonal precisions with means up to "
        "1e6; random frames with coordinates up to 2e6; random HMM topologies and data "
        "scales; awkward floats (subnormals, 1e300) in the files.")
    add("")
    add("| property | inputs | time |")
    add("|---|---:|---:|")
    for r in props:
        add(f"| {r['name']} | {r['inputs']} | {r['seconds']:.1f} s |")
    add("")
    add("## C++ under AddressSanitizer and UndefinedBehaviorSanitizer")
    add("")
    add("`scripts/sanitize.sh` (a stage of `scripts/test.sh`, after the normal ctest) "
        "builds the library and the C++ tests in `build/cpp-sanitize` with "
        "`-DRPDHMM_SANITIZE=address,undefined` (Debug at -O1, assertions on, "
        "`-fno-sanitize-recover=all`, leak detection on) and runs ctest. The Orocos KDL "
        "cross-check is left out of this build because it links Debian's uninstrumented "
        "KDL, urdfdom and TinyXML, and so is the packaging test, whose consumer is built "
        "without the sanitizers; both run in the normal stage.")
    add("")
    if san is not None:
        add(f"- tests: {san['tests']}, failed: {san['failed']}")
        add(f"- AddressSanitizer / LeakSanitizer reports: {san['asan_reports']}")
        add(f"- UndefinedBehaviorSanitizer reports: {san['ubsan_reports']}")
        how = "a fresh build and the run" if san["fresh"] else \
            "reconfiguring an existing build directory, rebuilding what changed and the run"
        add(f"- `scripts/sanitize.sh` took {san['seconds']:.0f} s on this machine "
            f"({how}; {os.cpu_count()} cores, `JOBS` = "
            f"{os.environ.get('JOBS', os.cpu_count())})")
        if san.get("fuzz"):
            add("")
            add("`tests/cpp/test_fuzz.cpp` is a seeded random driver of the exported generator, "
                "HMM and frame entry points: valid and invalid shapes, NaN, infinities, huge "
                "and denormal values, random windows and topologies. Every call must return "
                "finite output (or a documented -inf log-likelihood) or throw "
                "`std::invalid_argument`. It runs in both ctest stages, bounded by "
                "`RPDHMM_FUZZ_SECONDS` (default 20 s for the three targets) and "
                "`RPDHMM_FUZZ_ITERATIONS`; `RPDHMM_FUZZ_SEED` picks another seed. In the "
                "sanitizer build:")
            add("")
            add("| target | inputs | calls | returned | refused | time | seed | passed |")
            add("|---|---:|---:|---:|---:|---:|---:|---|")
            for f in san["fuzz"]:
                add(f"| {f['target']} | {f['inputs']} | {f['calls']} | {f['returned']} | "
                    f"{f['refused']} | {f['seconds']:.1f} s | {f['seed']} | "
                    f"{'yes' if f['passed'] else '**no**'} |")
        if san["tail"]:
            add("")
            add("```")
            add(san["tail"])
            add("```")
    else:
        add("Not run this time.")
    add("")
    add("## Threads")
    add("")
    t = suites["threads"]
    add(f"`tests/python/test_threads.py` ({t['tests']} tests, {t['failures'] + t['errors']} "
        "failed): HMM fit, score, posteriors and Viterbi; the generator, its covariance "
        "blocks and seeded samples; frames and candidate features, each run 3 times on 4 "
        "threads interleaved, equal the serial results bit for bit. The learner on a "
        "`ThreadPoolExecutor` gives the same models as serially, and 20 concurrent "
        "`Model.save` calls to one path leave one whole, loadable file.")
    add("")
    add("## Numerical edges")
    add("")
    e = edges
    add(f"- **A million frames**: `mlpg_states` with 10^6 feature frames (m = 2) takes "
        f"{e['million_generate_s']:.2f} s, is finite ({e['million_finite']}) and sits on "
        f"the state means away from the switch to {e['million_error']:.1e}; the HMM "
        f"scores the 10^6 feature frames in {e['million_score_s']:.2f} s (finite: "
        f"{e['million_score_finite']}). Memory is O(T m^2); the state sequence of a "
        "generation is limited to 2^40 frames (beyond, and for durations whose sum "
        "overflows, a ValueError).")
    offs = ", ".join(f"{o:.0e} px: {v:.1e} px" for o, v in e["offsets"].items())
    rel = max(v / o for o, v in e["offsets"].items())
    add(f"- **Coordinates in the millions**: a learned C1 verb generated in a scene moved "
        f"by an offset gives the trajectory moved by the offset, to ({offs}), at most "
        f"{rel:.1e} of the offset: the rounding of the coordinates themselves. Inputs whose "
        "products P mu overflow the double range (means near 1e308, or 1e300 with "
        "precisions of 1e10) are refused instead of returning NaN.")
    add("- **Nearly singular covariances** (one eigenvalue 1/cond of the others):")
    add("")
    add("| condition number | precisions_from_covariances | HMM scoring | generation |")
    add("|---:|---|---|---|")
    for cond, row in e["conditions"].items():
        add(f"| {cond:.0e} | {row['inverse']} | {row['hmm']} | {row['generate']} |")
    add("")
    add("The generator's banded Cholesky refuses a system it cannot factor to working "
        "precision (relative pivot tolerance) and names the argument; the HMM only needs "
        "each covariance's Cholesky factor and scores as long as it exists. A weak "
        "static precision (position precision s, delta precisions 1, diagonal): "
        + ", ".join(f"s = {k:.0e}: {v}" for k, v in e["static"].items()) + ".")
    add("")
    add("## What was found and fixed")
    add("")
    for line in FINDINGS:
        add(f"- {line}")
    add("")
    add("## Test files and their results in this run")
    add("")
    add("| suite | file | tests | failed | skipped | time |")
    add("|---|---|---:|---:|---:|---:|")
    for name, r in suites.items():
        add(f"| {name} | `{r['file']}` | {r['tests']} | {r['failures'] + r['errors']} | "
            f"{r['skipped']} | {_fmt_s(r['seconds'])} |")
    add("")
    return "\n".join(L)


#: The defects these suites found (each fixed in its own commit, with a test).
FINDINGS = [
    "HMM kernels: sequence lengths whose int64 sum wrapped around to len(X) "
    "(2^62, 2^62, 2^62, 2^62 + T) passed the check and the kernels read past X: a "
    "segfault from Python. Both the kernel and the Python check now refuse them.",
    "pin_start / generation: durations near 2^63 (a damaged model file) wrapped the state "
    "sequence length around; the expansion wrote past its buffer (heap corruption, "
    "abort). The total is checked before each addition.",
    "Generator: finite input whose products P mu overflow returned a trajectory of NaN "
    "silently; now a ValueError naming the means (banded and CHOLMOD paths).",
    "Writers: LeftToRightHMM.save and the robot's CSV, NPZ, calibration and figure writers "
    "wrote straight into the target; Model.save did not flush before its rename and used "
    "a per-process temporary name that threads shared. All go through one atomic writer.",
    "LeftToRightHMM.load: truncated, corrupted or foreign files raised BadZipFile, "
    "KeyError, zlib.error or AttributeError; now ValueError naming the problem. Float "
    "lengths of inf/NaN are a TypeError instead of a cast of garbage.",
    "Model.load: AttributeError, OverflowError, RecursionError, a bare ValueError and "
    "IsADirectoryError on damaged files, and NaN or negative durations and windows that "
    "do not fit the means accepted; all are ModelFormatError now.",
    "Dataset and scene loaders: OverflowError (integers beyond the float range), a bare "
    "ValueError (integers over 4300 digits), RecursionError (deep nesting) and "
    "IsADirectoryError; all are DataError naming the file and field now.",
    "Command line, outputs: a file in a missing directory, a directory, an input file (the "
    "model, the scene, a dataset's manifest) or one file for two options was found only "
    "at the write, after `train` had learned and `evaluate`/`execute` had printed their "
    "results, and the message named the writer's temporary file; `simulate` wrote TA-9 "
    "before it found RA-5 in the way and said to pass `overwrite=True`. All are refused "
    "before the work now; `requests.csv`, `evaluate --json` and the figures "
    "(`plotting.save`) are written atomically.",
    "Command line, numbers: `generate --samples 10**12` ended in a MemoryError traceback, "
    "10**20 in a pybind11 signature dump; at most 1000 now, and `--seed` is checked "
    "against the sampler's range as an argument. Unknown options were reported as "
    "`rpdhmm: error:` rather than by the subcommand; `evaluate` did not say which "
    "demonstration failed, `train` on an empty dataset not which dataset.",
    "Writers and special files: `-o` naming a device node, a FIFO or a symbolic link "
    "replaced it by a regular file (as root, `-o /dev/null` replaced the system's node), "
    "`-o -` wrote a file named `-`, a replaced 0600 file became 0644, `Model.save(dir)` "
    "named the temporary file and a full disk no file; `save_dataset(overwrite=True)` "
    "killed between its two renames left the data set missing; `generate --plot t.xyz` "
    "wrote the CSV before the figure format failed; `simulate` on a full disk left an "
    "empty folder; `| head -1` ended in \"error: Broken pipe\" and an ASCII terminal in an "
    "encoding error after the file was written.",
    "Calibration files (`execute --calibration`): RecursionError (deep nesting) and "
    "OverflowError (integers beyond the float range) escaped as tracebacks; undecodable "
    "bytes and over-long integers were reported without the file. All are ValueError "
    "naming the file and field now.",
]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--output", default=str(REPO / "docs" / "reliability.md"),
                   help="where to write the document ('-': standard output)")
    p.add_argument("--no-sanitizer", action="store_true", help="skip scripts/sanitize.sh")
    p.add_argument("--sanitizer-build", default=str(REPO / "build" / "cpp-sanitize"),
                   help="build directory of the sanitizer run")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    print("bad-input suite ...", flush=True)
    bad = run_bad_input()
    for cat, v in bad.items():
        print(f"  {cat}: {v['ok']}/{v['cases']} ok, crashes {v['crashes']}, hangs {v['hangs']}",
              flush=True)
    print("pytest suites ...", flush=True)
    suites, stats = run_pytest_suites()
    for name, r in suites.items():
        print(f"  {name}: {r['tests']} tests, {r['failures'] + r['errors']} failed", flush=True)
    san = None
    if not args.no_sanitizer:
        print("sanitizers (scripts/sanitize.sh) ...", flush=True)
        san = run_sanitizers(Path(args.sanitizer_build))
        print(f"  {san['tests']} tests, {san['failed']} failed, ASan {san['asan_reports']}, "
              f"UBSan {san['ubsan_reports']}, {san['seconds']:.0f} s", flush=True)
    print("numerical edges ...", flush=True)
    edges = measure_edges()
    text = render(bad, suites, stats, san, edges, time.perf_counter() - t0)
    if args.output == "-":
        print(text)
    else:
        Path(args.output).write_text(text + "\n", encoding="utf-8")
        print(f"wrote {args.output}")
    broken = (any(v["ok"] != v["cases"] or v["crashes"] or v["hangs"] for v in bad.values())
              or any(r["returncode"] not in (0,) for r in suites.values())
              or (san is not None and san["returncode"] != 0))
    return 1 if broken else 0


if __name__ == "__main__":
    sys.exit(main())
