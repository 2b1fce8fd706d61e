"""``python -m rpdhmm.experiments``: the paper's experiment and the baseline table."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .._inputs import int_argument


def _paper(args: argparse.Namespace) -> int:
    from .paper import format_results, run_experiment

    res = run_experiment(seed=args.seed, executor="serial" if args.serial else None)
    print(format_results(res))
    return 0


def _demonstrator3d(args: argparse.Namespace) -> int:
    from .demonstrator3d import format_results3d, run_demonstrator3d

    print(format_results3d(run_demonstrator3d(args.seed, args.L,
                                              executor="serial" if args.serial else None,
                                              positions=args.positions)))
    return 0


def _pairs(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    from .pairs import format_pairs, format_pairs_over_seeds, run_pairs

    if args.seeds < 1:
        parser.error(f"--seeds: expected an integer >= 1, got {args.seeds}")
    executor = "serial" if args.serial else None
    results = [run_pairs(args.seed + k, executor=executor) for k in range(args.seeds)]
    print(format_pairs(results[0]))
    if len(results) > 1:
        print()
        print(format_pairs_over_seeds(results))
    return 0


def _constraints(args: argparse.Namespace) -> int:
    from .constraints import (
        format_constraints,
        format_external_constraints,
        run_constraints,
        run_external_constraints,
    )
    from .harness import default_data_dir

    print(format_constraints(run_constraints(args.seed, args.radius,
                                             executor="serial" if args.serial else None)))
    data = args.data if args.data is not None else default_data_dir()
    if data is not None:
        print()
        print(format_external_constraints(run_external_constraints(data, args.radius,
                                                                   args.seed), args.radius))
    return 0


def _with_workers(jobs: int | None, run: Any) -> Any:
    """``run(executor)`` with a process pool of ``jobs`` workers (``None``: the
    learner's default, one per core; the executor ``None`` for one job): on an
    error or an interruption the workers are stopped at once."""
    if jobs is not None and jobs <= 1:
        return run(None)
    from ..learner import default_executor

    executor = default_executor(jobs)
    try:
        return run(executor)
    except BaseException:
        executor.kill_workers()
        raise
    finally:
        executor.shutdown()


def _check_jobs(args: argparse.Namespace, parser: argparse.ArgumentParser) -> None:
    if args.jobs is not None and args.jobs < 1:
        parser.error(f"--jobs: expected an integer >= 1, got {args.jobs}")


def _jobs_argument(p: argparse.ArgumentParser, what: str) -> None:
    """--jobs: the processes of a command that runs its jobs on a pool."""
    p.add_argument("--jobs", type=int_argument, default=None,
                   help=f"processes for {what} (default: one per core, at most 8, as the "
                        "learner's default executor; 1: all in this process)")


def _data_dir(args: argparse.Namespace, parser: argparse.ArgumentParser, *,
              required: bool) -> Path | None:
    """--jobs checked and the external data folder: --data, else the default
    (None when there is none and it is not ``required``)."""
    from .harness import default_data_dir

    _check_jobs(args, parser)
    data = args.data if args.data is not None else default_data_dir()
    if data is None and required:
        parser.error("--data: expected the folder of the external data sets, got none "
                     "(no ../shared/data here)")
    if data is not None and not Path(data).is_dir():
        parser.error(f"--data: expected the folder of the external data sets, got {data}")
    return data


def _references(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    from .references import format_references, run_references

    if args.seeds < 1:
        parser.error(f"--seeds: expected an integer >= 1, got {args.seeds}")
    data = _data_dir(args, parser, required=True)
    res = _with_workers(args.jobs, lambda ex: run_references(data, args.seeds, args.sets,
                                                             executor=ex))
    print(format_references(res))
    return 0


def _timing(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    from .timing import format_timing, run_timing

    if args.seeds < 1:
        parser.error(f"--seeds: expected an integer >= 1, got {args.seeds}")
    data = _data_dir(args, parser, required=False)
    print(format_timing(_with_workers(args.jobs, lambda ex: run_timing(
        data, args.sets, executor=ex, seeds=args.seeds))))
    return 0


def _behind(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    from . import figures
    from .behind import (
        format_folds,
        format_robottasks,
        format_seeds,
        reach_target_folds,
        run_robottasks,
        run_seeds,
    )

    if args.seeds < 1:
        parser.error(f"--seeds: expected an integer >= 1, got {args.seeds}")
    if args.figures is not None and args.figures.exists() and not args.figures.is_dir():
        parser.error(f"--figures: expected a folder, got the file {args.figures}")
    data = _data_dir(args, parser, required=False)
    res = _with_workers(args.jobs, lambda ex: run_seeds(args.seeds, executor=ex))
    print(format_seeds(res))
    folds = tasks = None
    if data is not None:
        folds = _with_workers(args.jobs, lambda ex: reach_target_folds(data, executor=ex))
        print()
        print(format_folds(folds))
        tasks = _with_workers(args.jobs, lambda ex: run_robottasks(data, executor=ex))
        print()
        print(format_robottasks(tasks))
    if args.figures is not None:
        args.figures.mkdir(parents=True, exist_ok=True)
        written = [figures.save(figures.seed_errors(
            res.rows, f"Demonstrator, TA-9 -> RA-5, seeds 0-{args.seeds - 1}"),
            args.figures / "behind_seeds.png", dpi=90)]
        if folds is not None:
            written.append(figures.save(figures.held_out_generations(
                [f.panel for f in folds],
                "reach_target, leave-one-out: the held-out demonstration, rpdhmm and TP-GMM "
                "(given the true frame); arrows: the objects' headings"),
                args.figures / "behind_reach_target.png", dpi=90))
        if tasks is not None:
            written.append(figures.save(figures.paired_differences(
                tasks.rows, "rpdhmm", "clfd RoboTasks, leave-one-out (seed 0): rpdhmm's D "
                "minus the best peer's,\none dot per held-out demonstration (red: mean ± 1 "
                "s.e.)", unit="mm"), args.figures / "behind_robottasks.png", dpi=90))
        print()
        for path in written:
            print(f"wrote {path}")
    return 0


def _baselines(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    from .harness import (
        ROBOTTASKS,
        baseline_table,
        default_data_dir,
        reference_counts,
        reference_table,
    )

    _check_jobs(args, parser)
    data = args.data if args.data is not None else default_data_dir()
    if data is not None and not Path(data).is_dir():
        parser.error(f"--data {data}: not a directory")
    if args.references:
        if data is None:
            parser.error("--references needs the external data sets (--data DIR)")
        names = [n for n in args.sets if n != ROBOTTASKS]
        if not names:
            parser.error(f"--references: expected a 2-D external data set in --sets, got "
                         f"{' '.join(args.sets)}")
        print(reference_table(reference_counts(data, seed=args.seed, names=names)))
        return 0
    print(_with_workers(args.jobs, lambda ex: baseline_table(
        data, seed=args.seed, names=args.sets, include_demonstrator=not args.no_demonstrator,
        executor=ex)))
    return 0


def _external_arguments(p: argparse.ArgumentParser, sets: Sequence[str]) -> None:
    """--data, --sets and --jobs of a command over the external data sets."""
    p.add_argument("--data", type=Path, default=None,
                   help="folder with the external data sets (default: $RPDHMM_SHARED/data or "
                        "../shared/data when present)")
    p.add_argument("--sets", nargs="+", choices=sets, default=list(sets),
                   help="external data sets to run")
    _jobs_argument(p, "the jobs")
    p.set_defaults(subparser=p)


def build_parser() -> tuple[argparse.ArgumentParser, argparse.ArgumentParser]:
    from .external import DATA_SETS
    from .harness import ROBOTTASKS

    sets = (*DATA_SETS, ROBOTTASKS)

    parser = argparse.ArgumentParser(
        prog="python -m rpdhmm.experiments",
        description="The paper's experiment on the embedded demonstrator, and the comparison "
                    "with the peers given the true frame.",
    )
    sub = parser.add_subparsers(dest="command", required=True,
                                metavar="{paper,demonstrator3d,pairs,constraints,references,"
                                        "timing,behind,baselines}")
    paper = sub.add_parser(
        "paper", help="Table II, the references, D against L and recognition (Sec. V-VI)",
        description="Learn every verb from TA-2 ... TA-9 of the embedded demonstrator and print "
                    "Table II, the references, D against L, recognition and the generation "
                    "variants at L = 9.")
    paper.add_argument("--seed", type=int_argument, default=0, help="demonstrator seed (default 0)")
    paper.add_argument("--serial", action="store_true", help="run the jobs in this process")
    d3 = sub.add_parser(
        "demonstrator3d", help="Table II, the references, D and θ of the 3-D demonstrator",
        description="Learn TA-L of the 3-D demonstrator (positions in mm and orientations) "
                    "and print Table II, the references of the C1/C2 demonstrations, and D "
                    "and the orientation error θ on RA-5.")
    d3.add_argument("--seed", type=int_argument, default=0, help="demonstrator seed (default 0)")
    d3.add_argument("--L", type=int_argument, default=9, choices=range(2, 10), metavar="L",
                    help="training demonstrations per verb, 2-9 (default 9)")
    d3.add_argument("--serial", action="store_true", help="run the jobs in this process")
    d3.add_argument("--positions", action="store_true",
                    help="learn from the positions alone (position verbs)")
    pairs = sub.add_parser(
        "pairs", help="the demonstrator's two verbs with two references",
        description="Learn place-between and pass-between from their TA-9 and print the "
                    "chosen type, the references found, the state count and D on RA-5, "
                    "beside the learner limited to one reference (rpdhmm.experiments.pairs).")
    pairs.add_argument("--seed", type=int_argument, default=0,
                       help="demonstrator seed (default 0)")
    pairs.add_argument("--seeds", type=int_argument, default=1,
                       help="demonstrator seeds from --seed on (default 1): with more, the "
                            "references and D over all of them too")
    pairs.add_argument("--serial", action="store_true", help="run the jobs in this process")
    pairs.set_defaults(subparser=pairs)
    con = sub.add_parser(
        "constraints", help="clearance on the demonstrator's RA-5 scenes",
        description="Generate every RA-5 request of the demonstrator free, with clearance "
                    "from the other objects, and with a new object on the free path; print "
                    "whether clearance holds and D (docs/constraints.md).")
    con.add_argument("--seed", type=int_argument, default=0, help="demonstrator seed (default 0)")
    con.add_argument("--radius", type=float, default=12.0,
                     help="clearance radius, px (default 12)")
    con.add_argument("--serial", action="store_true", help="run the jobs in this process")
    con.add_argument("--data", type=Path, metavar="DIR",
                     help="the shared data folder: also the external data sets, leave-one-out "
                          "(default: $RPDHMM_SHARED/data or ../shared/data when present)")
    ref = sub.add_parser(
        "references", help="reference accuracy among distractors over many placements",
        description="Learn every 2-D external data set whole for seeds 0 .. S-1 (new "
                    "distractor placements) and print how often the learner finds the target, "
                    "beside what the end alone can tell (rpdhmm.experiments.references).")
    ref.add_argument("--seeds", type=int_argument, default=10,
                     help="placements per set and placement (default 10)")
    _external_arguments(ref, DATA_SETS)
    tim = sub.add_parser(
        "timing", help="D with the state durations following the scene, against the average",
        description="Learn with scene_timing=True and generate with the durations following "
                    "the scene and with the training average: leave-one-out on the external "
                    "data sets (when present) and TA-9 -> RA-5 on the demonstrators (the "
                    "seven verbs, the two with two references, the 3-D verbs).")
    _external_arguments(tim, DATA_SETS)
    tim.add_argument("--seeds", type=int_argument, default=1,
                     help="demonstrator seeds 0 .. S-1 (default 1)")
    beh = sub.add_parser(
        "behind", help="the rows where rpdhmm stays behind a peer, and why",
        description="The demonstrator's TA-9 -> RA-5 over many seeds (D per verb with "
                    "standard errors, rpdhmm against the best given-frame peer) and, with "
                    "the external data, reach_target's leave-one-out folds and the clfd "
                    "RoboTasks folds (rpdhmm.experiments.behind).")
    beh.add_argument("--seeds", type=int_argument, default=10,
                     help="demonstrator seeds 0 .. S-1 (default 10)")
    beh.add_argument("--figures", type=Path, metavar="DIR",
                     help="also write behind_seeds.png (and, with the external data, "
                          "behind_reach_target.png and behind_robottasks.png) here")
    beh.add_argument("--data", type=Path, default=None,
                     help="folder with the external data sets (default: $RPDHMM_SHARED/data or "
                          "../shared/data when present)")
    _jobs_argument(beh, "the seeds and the folds")
    beh.set_defaults(subparser=beh)
    base = sub.add_parser(
        "baselines", help="the given-frame baseline table (markdown)",
        description="Print the given-frame baseline table (markdown): leave-one-out on the "
                    "external data sets and train/test on the demonstrator.")
    base.add_argument(
        "--data", type=Path, default=None,
        help="folder with the external data sets (default: $RPDHMM_SHARED/data or ../shared/data)")
    base.add_argument("--seed", type=int_argument, default=0,
                      help="distractor and demonstrator seed (default 0)")
    base.add_argument("--sets", nargs="+", choices=sets, default=list(sets),
                      help=f"external data sets to run ({ROBOTTASKS}: the 3-D pose table of "
                           "the clfd RoboTasks tasks)")
    base.add_argument("--no-demonstrator", action="store_true", help="skip the demonstrator rows")
    _jobs_argument(base, "the leave-one-out folds and the demonstrator's verbs")
    base.add_argument("--references", action="store_true",
                      help="instead: the references the learner finds learning each whole "
                           "external data set")
    return parser, base


def main(argv: Sequence[str] | None = None) -> int:
    parser, base = build_parser()
    args = parser.parse_args(argv)
    if args.command == "paper":
        return _paper(args)
    if args.command == "constraints":
        return _constraints(args)
    if args.command == "demonstrator3d":
        return _demonstrator3d(args)
    if args.command == "pairs":
        return _pairs(args, args.subparser)
    if args.command == "references":
        return _references(args, args.subparser)
    if args.command == "timing":
        return _timing(args, args.subparser)
    if args.command == "behind":
        return _behind(args, args.subparser)
    return _baselines(args, base)


if __name__ == "__main__":
    sys.exit(main())
