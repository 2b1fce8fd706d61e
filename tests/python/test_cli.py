"""The rpdhmm command line: every subcommand end to end, its failure paths,
the progress bar.

Most runs call :func:`rpdhmm.cli.main` in this process; a few go through
``python -m rpdhmm`` in a subprocess to check the real exit status and
stderr. The model is learned once (TA-4 of the simulated data, state counts
6 and 10) and compared with the API on the same data.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import rpdhmm
from rpdhmm import cli
from rpdhmm.experiments.demonstrator import VERBS, make_experiment
from rpdhmm.experiments.paper import run_experiment
from rpdhmm.learner import LearnerConfig

SEED = 0
TAKE = 4
STATES = (6, 10)
SUBCOMMANDS = ("demo", "simulate", "train", "generate", "recognize", "evaluate", "inspect",
               "execute")


def _has_pinocchio() -> bool:
    try:
        import pinocchio  # noqa: F401
    except ImportError:
        return False
    return True


def run(argv, capsys) -> tuple[int, str, str]:
    """main(argv) in this process: (exit status, stdout, stderr)."""
    try:
        code = cli.main([str(a) for a in argv])
    except SystemExit as exc:  # argparse (--help, usage errors)
        code = exc.code if isinstance(exc.code, int) else 1
    out, err = capsys.readouterr()
    return code, out, err


def run_process(argv, cwd=None) -> subprocess.CompletedProcess:
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "rpdhmm", *map(str, argv)], cwd=cwd,
                          capture_output=True, text=True, env=env, timeout=300)


def assert_one_line_error(code: int, err: str, sub: str) -> None:
    assert code == 2, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"rpdhmm {sub}: error: "), err


# ----------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("cli")


@pytest.fixture(scope="module")
def data(work) -> Path:
    root = work / "data"
    code = cli.main(["simulate", "-o", str(root), "--seed", str(SEED), "-q"])
    assert code == 0
    return root


@pytest.fixture(scope="module")
def model_path(work, data) -> Path:
    path = work / "verbs.json"
    code = cli.main(["train", str(data / "TA-9"), "-o", str(path), "--take", str(TAKE),
                     "--states", ",".join(map(str, STATES)), "--serial", "-q"])
    assert code == 0
    return path


@pytest.fixture(scope="module")
def api():
    return run_experiment(seed=SEED, sizes=(TAKE,), config=LearnerConfig(state_counts=STATES),
                          executor="serial")


@pytest.fixture(scope="module")
def request_place_on(data) -> dict:
    """The first RA-5 place-on request from requests.csv."""
    lines = (data / "requests.csv").read_text(encoding="utf-8").splitlines()
    header = lines[0].split(",")
    rows = [dict(zip(header, ln.split(","))) for ln in lines[1:]]
    row = next(r for r in rows if r["verb"] == "place-on")
    row["scene"] = str(data / row["scene"])
    return row


# ----------------------------------------------------------------------------- help


@pytest.mark.parametrize("sub", SUBCOMMANDS)
def test_every_subcommand_has_help(sub, capsys):
    code, out, _ = run([sub, "--help"], capsys)
    assert code == 0
    assert out.startswith(f"usage: rpdhmm {sub}")
    assert "--quiet" in out


def test_top_level_help_lists_the_subcommands(capsys):
    code, out, _ = run(["--help"], capsys)
    assert code == 0
    for sub in SUBCOMMANDS:
        assert sub in out
    code, out, _ = run(["--version"], capsys)
    assert code == 0 and rpdhmm.__version__ in out


# ----------------------------------------------------------------------------- simulate


def test_simulate_writes_the_documented_datasets(data):
    exp = make_experiment(SEED)
    ta9 = rpdhmm.load_dataset(data / "TA-9")
    ra5 = rpdhmm.load_dataset(data / "RA-5")
    assert [d.id for d in ta9] == [d.id for d in exp.ta9]
    assert [d.id for d in ra5] == [d.id for d in exp.test]
    for a, b in zip(ra5, exp.test):
        np.testing.assert_array_equal(a.trajectory, b.trajectory)
    truth = rpdhmm.load_ground_truth(data / "RA-5")
    assert truth == {k: v for k, v in exp.truth.items() if k.startswith("RA-")}
    scene = rpdhmm.load_scene(data / "scenes" / f"{exp.requests[0].id}.json")
    assert scene == exp.requests[0].scene


def test_simulate_refuses_to_overwrite(data, capsys):
    code, _, err = run(["simulate", "-o", data], capsys)
    assert_one_line_error(code, err, "simulate")
    assert "--force" in err


# ----------------------------------------------------------------------------- train, inspect


def test_train_learns_what_the_api_learns(model_path, api):
    model = rpdhmm.Model.load(model_path)
    assert {v: model[v].type for v in model} == api.table2
    assert {v: model[v].n_states for v in model} == api.states
    for v in model:
        np.testing.assert_array_equal(model[v].hmm.means_, api.models[TAKE][v].hmm.means_)
        assert model[v].training["references"] == api.reports[TAKE][v].references


def test_train_prints_the_learning_report(work, data, capsys):
    code, out, err = run(["train", data / "TA-9", "-o", work / "small.json", "--take", 2,
                          "--states", 6, "--serial", "-q"], capsys)
    assert code == 0 and err == ""
    lines = out.splitlines()
    assert lines[0].split()[:6] == ["verb", "demos", "type", "states", "seconds", "refs"]
    for verb in VERBS:
        row = next(ln for ln in lines if ln.startswith(verb + " "))
        cells = row.split()
        assert cells[1] == "2" and cells[2] in ("C1", "C2", "C3", "C4") and cells[3] == "6"
        assert float(cells[4]) > 0
    assert "wrote" in lines[-1] and (work / "small.json").is_file()


def test_inspect_shows_verbs_types_states_and_version(model_path, api, capsys):
    code, out, _ = run(["inspect", model_path], capsys)
    assert code == 0
    written = json.loads(Path(model_path).read_text(encoding="utf-8"))["version"]
    assert written == 2  # no verb with timing: the version older rpdhmm reads
    assert (f"format rpdhmm-model version {written}" in out
            and f"rpdhmm {rpdhmm.__version__}" in out)
    model = rpdhmm.Model.load(model_path)
    for v in model:
        vm = model[v]
        durations = " ".join(str(int(d)) for d in vm.durations)
        assert any(ln.split()[:3] == [v, vm.type, str(vm.n_states)] and durations in ln
                   for ln in out.splitlines()), v
        assert f"{v}: training references" in out
    refs = api.reports[TAKE]["place-on"]
    assert ", ".join(f"{i}:{r}" for i, r in zip(refs.demonstration_ids, refs.references)) in out


# ----------------------------------------------------------------------------- generate


def test_generate_writes_the_model_trajectory(work, model_path, request_place_on, capsys):
    r = request_place_on
    out_csv, out_png = work / "traj.csv", work / "traj.png"
    code, out, err = run(["generate", model_path, "--scene", r["scene"], "--verb", "place-on",
                          "--trajector", r["trajector"], "--reference", r["reference"],
                          "-o", out_csv, "--plot", out_png, "--samples", 2, "--seed", 7],
                         capsys)
    assert code == 0, err
    assert "rpdhmm generate: place-on" in out and "wrote" in out
    model = rpdhmm.Model.load(model_path)
    scene = rpdhmm.load_scene(r["scene"])
    g = model.generate(scene, "place-on", r["trajector"], r["reference"], samples=2, seed=7)
    np.testing.assert_array_equal(rpdhmm.read_trajectory_csv(out_csv), g.trajectory)
    for k in (1, 2):
        np.testing.assert_array_equal(
            rpdhmm.read_trajectory_csv(work / f"traj_sample{k}.csv"), g.samples[k - 1])
    assert out_png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_generate_without_output_writes_csv_to_stdout(work, model_path, request_place_on,
                                                      capsys):
    r = request_place_on
    code, out, err = run(["generate", model_path, "--scene", r["scene"], "--verb", "place-on",
                          "--trajector", r["trajector"], "--reference", r["reference"],
                          "--anchoring", "paper", "--pin", "state"], capsys)
    assert code == 0
    path = work / "stdout.csv"
    path.write_text(out, encoding="utf-8")
    model = rpdhmm.Model.load(model_path)
    g = model.generate(rpdhmm.load_scene(r["scene"]), "place-on", r["trajector"],
                       r["reference"], anchoring="paper", pin="state")
    np.testing.assert_array_equal(rpdhmm.read_trajectory_csv(path), g.trajectory)
    assert "rpdhmm generate: place-on" in err  # the summary goes to stderr


def _run_without(module: str, argv) -> subprocess.CompletedProcess:
    """The CLI in a process where ``module`` cannot be imported."""
    code = (f"import sys; sys.modules[{module!r}] = None\n"
            "from rpdhmm.cli import main\nsys.exit(main(sys.argv[1:]))")
    return subprocess.run([sys.executable, "-c", code, *map(str, argv)], capture_output=True,
                          text=True, timeout=120)


@pytest.mark.parametrize("sub", ["demo", "generate", "execute"])
def test_drawing_without_matplotlib_is_refused_before_any_work(sub, work, model_path,
                                                                request_place_on):
    r = request_place_on
    out = work / f"nomatplotlib-{sub}"
    gen = [model_path, "--scene", r["scene"], "--verb", "place-on", "--trajector",
           r["trajector"], "--reference", r["reference"]]
    argv = {"demo": ["demo", "--out", out],
            "generate": ["generate", *gen, "-o", f"{out}.csv", "--plot", f"{out}.png"],
            "execute": ["execute", *gen, "-o", f"{out}.csv", "--plot", out]}[sub]
    proc = _run_without("matplotlib", argv)
    assert proc.returncode == 2, proc.stderr
    assert proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert proc.stderr.startswith(f"rpdhmm {sub}: error: drawing ")
    assert 'needs matplotlib, which is not installed: pip install "rpdhmm[plot]"' in proc.stderr
    assert not [p for p in work.iterdir() if p.name.startswith(f"nomatplotlib-{sub}")]


def test_generate_without_matplotlib_still_writes_csv(work, model_path, request_place_on):
    r = request_place_on
    out = work / "nomatplotlib-ok.csv"
    proc = _run_without("matplotlib", [
        "generate", model_path, "--scene", r["scene"], "--verb", "place-on", "--trajector",
        r["trajector"], "--reference", r["reference"], "-o", out])
    assert proc.returncode == 0, proc.stderr
    assert out.read_text(encoding="utf-8").startswith("x,y\n")


def test_generate_c3_verb_needs_no_reference(model_path, request_place_on, capsys):
    r = request_place_on
    code, out, _ = run(["generate", model_path, "--scene", r["scene"], "--verb", "raise",
                        "--trajector", r["trajector"]], capsys)
    assert code == 0 and out.startswith("x,y\n")


# ----------------------------------------------------------------------------- recognize, evaluate


def test_recognize_ranks_the_generating_pair_first(work, model_path, request_place_on, capsys):
    r = request_place_on
    traj = work / "recognize.csv"
    model = rpdhmm.Model.load(model_path)
    scene = rpdhmm.load_scene(r["scene"])
    rpdhmm.write_trajectory_csv(traj, model.generate(scene, "place-on", r["trajector"],
                                                     r["reference"]).trajectory)
    code, out, _ = run(["recognize", model_path, "--scene", r["scene"], "--trajectory", traj,
                        "--top", 3], capsys)
    assert code == 0
    assert f"best: place-on relative to {r['reference']}" in out
    assert f"trajector {r['trajector']} (the object nearest" in out
    rows = [ln.split() for ln in out.splitlines()[3:]]
    assert len(rows) == 3 and rows[0][:3] == ["1", "place-on", r["reference"]]
    scores = [float(row[3]) for row in rows]
    assert scores == sorted(scores, reverse=True)


def test_evaluate_matches_the_experiment(work, model_path, data, api, capsys):
    out_json = work / "evaluate.json"
    code, out, _ = run(["evaluate", model_path, data / "RA-5", "--json", out_json], capsys)
    assert code == 0
    doc = json.loads(out_json.read_text(encoding="utf-8"))
    for verb, d in doc["D"].items():
        assert d == pytest.approx(api.D[verb][TAKE], rel=1e-12), verb
        assert f"{d:.2f}" in out
    assert doc["recognition_accuracy"] == pytest.approx(api.recognition_accuracy)
    assert doc["references"] == {v: ["ground truth"] for v in VERBS}
    assert f"verb recognition {doc['recognised']}/{doc['demonstrations']}" in out
    # position verbs: no orientation error, the table and the file as they were
    assert list(doc) == ["D", "D_per_demonstration", "recognition_accuracy", "recognised",
                         "demonstrations", "skipped", "references"]
    assert out.splitlines()[0].split() == ["verb", "type", "demos", "D", "[px]", "recognised",
                                           "references", "from"]
    assert "orientation" not in out


def test_evaluate_without_ground_truth_uses_the_best_reference(work, model_path, data,
                                                               capsys):
    demos = rpdhmm.load_dataset(data / "RA-5")
    plain = work / "RA-5-plain"
    rpdhmm.save_dataset(plain, demos)
    code, out, _ = run(["evaluate", model_path, plain, "--json", work / "plain.json"], capsys)
    assert code == 0 and "recognised" in out
    doc = json.loads((work / "plain.json").read_text(encoding="utf-8"))
    assert doc["references"] == {v: ["recognised"] for v in VERBS}
    assert all(np.isfinite(d) and d >= 0 for d in doc["D"].values())


# ----------------------------------------------------------------------------- execute


@pytest.mark.skipif(not _has_pinocchio(), reason="needs Pinocchio")
def test_execute_plans_the_joint_trajectory(work, model_path, request_place_on, capsys):
    from rpdhmm import robot

    r = request_place_on
    prefix = work / "arm"
    code, out, err = run(["execute", model_path, "--scene", r["scene"], "--verb", "place-on",
                          "--trajector", r["trajector"], "--reference", r["reference"],
                          "-o", work / "joints.csv", "--npz", work / "joints.npz",
                          "--plot", prefix], capsys)
    assert code == 0, err
    assert "waypoints:" in out and "converged" in out and "time scale x" in out
    _times, q, names = robot.load_trajectory_csv(work / "joints.csv")
    jt = robot.load_trajectory_npz(work / "joints.npz")
    np.testing.assert_array_equal(q, jt.q)
    assert len(names) == 7 and q.shape[0] == len(jt.status)
    assert f"waypoints: {len(jt.status)}; converged: {int(jt.converged.sum())}" in out
    for name in ("joints", "tool_path"):
        assert Path(f"{prefix}_{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.skipif(not _has_pinocchio(), reason="needs Pinocchio")
def test_execute_takes_a_named_calibration(work, model_path, request_place_on, capsys):
    """--calibration front (the default) or table (the image as a table top):
    the targets are the image trajectory through that map."""
    from rpdhmm import robot

    r = request_place_on
    gen = ["execute", model_path, "--scene", r["scene"], "--verb", "place-on",
           "--trajector", r["trajector"], "--reference", r["reference"]]
    runs = {}
    for name in ("front", "table", None):
        npz = work / f"cal_{name}.npz"
        extra = ["--calibration", name] if name else []
        code, _out, err = run([*gen, *extra, "--npz", npz], capsys)
        assert code == 0, err
        runs[name] = robot.load_trajectory_npz(npz)
    assert runs[None].targets.tobytes() == runs["front"].targets.tobytes()
    # the same image points: the table's targets lie at one height, the front's in one x
    assert np.ptp(runs["table"].targets[:, 2]) == 0.0 and np.ptp(runs["front"].targets[:, 0]) == 0
    img_front = robot.named_calibration("front").to_image(runs["front"].targets)
    img_table = robot.named_calibration("table").to_image(runs["table"].targets)
    np.testing.assert_allclose(img_front, img_table, atol=1e-9)


@pytest.mark.skipif(not _has_pinocchio(), reason="needs Pinocchio")
def test_execute_sim_measures_the_verb_and_writes_strip_and_video(work, model_path,
                                                                  request_place_on, capsys):
    pytest.importorskip("rpdhmm.robot.sim", exc_type=ImportError)
    r = request_place_on
    gen = ["execute", model_path, "--scene", r["scene"], "--verb", "place-on",
           "--trajector", r["trajector"], "--reference", r["reference"]]
    code, out, err = run([*gen, "--sim", "--plot", work / "sim", "--video", work / "sim.mp4"],
                         capsys)
    assert code == 0, err
    assert "simulated world: " in out and "off the target (resting on top of the landmark)" in out
    assert Path(f"{work / 'sim'}_strip.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert any(work.glob("sim.*")) and "sim_strip.png" in out


@pytest.mark.skipif(not _has_pinocchio(), reason="needs Pinocchio")
def test_execute_video_needs_sim(work, model_path, request_place_on, capsys):
    r = request_place_on
    code, _out, err = run(["execute", model_path, "--scene", r["scene"], "--verb", "place-on",
                           "--trajector", r["trajector"], "--reference", r["reference"],
                           "--video", work / "v.mp4"], capsys)
    assert_one_line_error(code, err, "execute")
    assert "argument --video: expected together with --sim" in err


def test_execute_tool_offset_moves_the_tool_point_onto_the_path(work, model_path,
                                                                request_place_on, capsys):
    """A position verb with --tool-offset: the tool point (the flange's pose
    times the offset) follows the generated path, pointing down; the flange
    is the offset away."""
    from rpdhmm import robot

    r = request_place_on
    base = ["execute", model_path, "--scene", r["scene"], "--verb", "place-on", "--trajector",
            r["trajector"], "--reference", r["reference"], "-q"]
    code, plain, err = run([*base, "--npz", work / "plain.npz"], capsys)
    assert code == 0, err
    code, out, err = run([*base, "--tool-offset", "0.02,0,0.12", "--npz", work / "tcp.npz"],
                         capsys)
    assert code == 0, err
    assert "on the pa10 (7 joints), tool offset (0.02, 0, 0.12) m\n" in out
    # without the option the summary is what it was
    assert "tool offset" not in plain
    assert plain.splitlines()[0] == out.splitlines()[0].split(", tool offset")[0]
    jt = robot.load_trajectory_npz(work / "tcp.npz")
    assert jt.all_converged
    flange = robot.load_robot("pa10")
    poses = np.array([flange.tool_pose(q) for q in jt.q])
    tool = poses[:, :3, 3] + poses[:, :3, :3] @ np.array([0.02, 0.0, 0.12])
    assert np.linalg.norm(tool - jt.targets, axis=1).max() < 1e-6
    np.testing.assert_allclose(jt.targets, robot.load_trajectory_npz(work / "plain.npz").targets)
    # the tool points down, so the flange is 0.12 m above the path; the tool is
    # 0.02 m along its x axis, which points toward the robot, so the flange is
    # 0.02 m farther out
    np.testing.assert_allclose(poses[:, :3, 3] - jt.targets,
                               np.tile([0.02, 0.0, 0.12], (len(jt.q), 1)), atol=1e-6)


def test_execute_tool_offset_is_parsed_as_the_library_takes_it():
    from rpdhmm import cli

    base = ["execute", "m.json", "--scene", "s.json", "--verb", "v", "--trajector", "a"]
    parser = cli.build_parser()
    assert parser.parse_args(base).tool_offset is None
    # a value that starts with a minus sign is given with '='
    assert parser.parse_args([*base, "--tool-offset=-0.05,0,0.1"]).tool_offset == [-0.05, 0, 0.1]
    assert parser.parse_args([*base, "--tool-offset", " 0, 0 ,1e-1,1,0,0,0"]).tool_offset == \
        [0.0, 0.0, 0.1, 1.0, 0.0, 0.0, 0.0]
    half = "0.7071067811865476"
    assert parser.parse_args([*base, "--tool-offset", f"0,0,0,{half},0,0,{half}"]).tool_offset \
        == [0.0, 0.0, 0.0, float(half), 0.0, 0.0, float(half)]


def test_execute_says_what_to_try_when_ik_does_not_converge():
    """The warning for unconverged waypoints names what to change."""
    from types import SimpleNamespace

    from rpdhmm import cli

    class Status:
        CONVERGED, STALLED, OUT_OF_REACH = "converged", "stalled", "out_of_reach"

    status = [Status.CONVERGED] * 3 + [Status.STALLED, Status.OUT_OF_REACH]
    jt = SimpleNamespace(converged=np.array([s == Status.CONVERGED for s in status]),
                         status=status, robot_name="ur5", target_orientations=None)
    text = cli._unconverged_advice(jt, Status)
    assert text.startswith("IK did not converge at 2 of 5 waypoints (1 beyond the arm's reach): "
                           "the ur5 cannot reach those positions with the tool pointing down; "
                           "try --tool-offset")
    assert text.endswith("a --calibration that puts the scene nearer the middle of the arm's "
                         "workspace, or another --robot")
    pose = SimpleNamespace(**{**vars(jt), "target_orientations": np.zeros((5, 4)),
                              "status": status[:4],
                              "converged": jt.converged[:4]})
    text = cli._unconverged_advice(pose, Status)
    assert text.startswith("IK did not converge at 1 of 4 waypoints: the ur5 cannot take those "
                           "tool poses")
    assert "try --tool-offset to say how the tool holds the object (without it the tool frame "\
           "is the object's, so an upright object points the tool's z axis up)" in text


def test_execute_without_pinocchio_is_one_line(model_path, request_place_on, capsys,
                                               monkeypatch):
    monkeypatch.setitem(sys.modules, "rpdhmm.robot", None)
    monkeypatch.delattr(rpdhmm, "robot", raising=False)
    r = request_place_on
    code, _, err = run(["execute", model_path, "--scene", r["scene"], "--verb", "place-on",
                        "--trajector", r["trajector"], "--reference", r["reference"]], capsys)
    assert_one_line_error(code, err, "execute")


# ----------------------------------------------------------------------------- failure paths


@pytest.fixture(scope="module")
def bad_files(work) -> dict[str, Path]:
    d = work / "bad"
    d.mkdir()
    (d / "broken.json").write_text("{not json", encoding="utf-8")
    (d / "scene_wrong.json").write_text('{"format": "rpdhmm-scene", "version": 1, '
                                        '"objects": {"a": [1, "x"]}}', encoding="utf-8")
    (d / "traj.csv").write_text("x,y\n1,2\n3,oops\n", encoding="utf-8")
    (d / "calib.json").write_text('{"format": "rpdhmm.calibration"}', encoding="utf-8")
    ds = d / "dataset"
    ds.mkdir()
    (ds / "manifest.json").write_text('{"format": "rpdhmm-dataset", "version": 1, '
                                      '"demonstrations": [{"id": "a"}]}', encoding="utf-8")
    return {"dir": d}


def _failure_cases(model, data, request, traj, bad):
    d = bad["dir"]
    scene = request["scene"]
    gen = ["generate", model, "--scene", scene, "--verb", "place-on", "--trajector",
           request["trajector"], "--reference", request["reference"]]
    return [
        ("generate", ["generate", d / "missing.json", *gen[2:]]),
        ("generate", ["generate", d / "broken.json", *gen[2:]]),
        ("generate", ["generate", model, "--scene", d / "broken.json", *gen[4:]]),
        ("generate", ["generate", model, "--scene", d / "scene_wrong.json", *gen[4:]]),
        ("generate", ["generate", model, "--scene", d / "missing.json", *gen[4:]]),
        ("generate", [*gen[:5], "fly-away", *gen[6:]]),
        ("generate", [*gen[:7], "ghost", *gen[8:]]),
        ("generate", [*gen[:9], "ghost"]),
        ("generate", gen[:8]),  # a C1 verb without its reference
        ("generate", [*gen, "--samples", "-3"]),
        ("generate", gen[:4]),  # missing required options
        ("recognize", ["recognize", model, "--scene", scene, "--trajectory",
                       d / "none.csv"]),
        ("recognize", ["recognize", model, "--scene", scene, "--trajectory", d / "traj.csv"]),
        ("recognize", ["recognize", model, "--scene", scene, "--trajectory", traj,
                       "--trajector", "ghost"]),
        ("recognize", ["recognize", d / "broken.json", "--scene", scene, "--trajectory", traj]),
        ("train", ["train", d / "nowhere", "-o", d / "m.json"]),
        ("train", ["train", d / "dataset", "-o", d / "m.json"]),
        ("train", ["train", data / "TA-9", "-o", d / "m.json", "--states", "6,x"]),
        ("evaluate", ["evaluate", model, d / "nowhere"]),
        ("evaluate", ["evaluate", d / "broken.json", data / "RA-5"]),
        ("inspect", ["inspect", d / "broken.json"]),
        ("inspect", ["inspect", d / "missing.json"]),
        ("execute", ["execute", *gen[1:5], "fly-away", *gen[6:]]),
        ("execute", ["execute", *gen[1:], "--calibration", d / "calib.json"]),
        ("execute", ["execute", *gen[1:], "--robot", "r2d2"]),
        ("demo", ["demo", "--out", d / "demo", "--sizes", "0,12", "--serial"]),
    ]


def test_bad_input_gives_one_line_and_status_2(model_path, data, request_place_on, bad_files,
                                               capsys):
    traj = bad_files["dir"] / "good.csv"
    rpdhmm.write_trajectory_csv(traj, np.array([[10.0, 20.0]] * 40))
    cases = _failure_cases(model_path, data, request_place_on, traj, bad_files)
    for sub, argv in cases:
        if sub == "execute" and not _has_pinocchio():
            continue
        code, _, err = run(argv, capsys)
        assert_one_line_error(code, err, sub)


def test_bad_input_in_a_real_process(model_path, request_place_on, bad_files):
    d = bad_files["dir"]
    r = request_place_on
    for sub, argv in [
        ("generate", ["generate", model_path, "--scene", r["scene"], "--verb", "ghost-verb",
                      "--trajector", r["trajector"], "--reference", r["reference"]]),
        ("inspect", ["inspect", d / "broken.json"]),
        ("train", ["train", d / "nowhere", "-o", d / "m.json"]),
    ]:
        proc = run_process(argv)
        assert_one_line_error(proc.returncode, proc.stderr, sub)
        assert proc.stdout == ""


def test_unexpected_errors_keep_their_traceback(monkeypatch):
    def boom(args):
        raise RuntimeError("a bug")

    monkeypatch.setattr(cli, "_cmd_inspect", boom)
    with pytest.raises(RuntimeError, match="a bug"):
        cli.main(["inspect", "whatever.json"])


def test_debug_variable_shows_the_traceback(monkeypatch, bad_files):
    monkeypatch.setenv("RPDHMM_DEBUG", "1")
    with pytest.raises(ValueError):
        cli.main(["inspect", str(bad_files["dir"] / "broken.json")])


def _files(root: Path) -> dict[str, bytes]:
    return {str(f.relative_to(root)): f.read_bytes() for f in sorted(root.rglob("*"))
            if f.is_file()}


def test_outputs_are_checked_before_the_work(work, model_path, data, request_place_on, capsys):
    """An output in a missing directory, a directory, an input or written twice
    was found only when the file was written: after the learning (train),
    after the results were printed (evaluate, execute, generate --plot), and
    the message named the writer's temporary file."""
    d = work / "outputs"
    d.mkdir()
    (d / "old.json").write_text("{}", encoding="utf-8")
    r = request_place_on
    gen = ["generate", model_path, "--scene", r["scene"], "--verb", "place-on", "--trajector",
           r["trajector"], "--reference", r["reference"]]
    cases = [
        ("train", ["train", data / "TA-9", "-o", d / "no" / "m.json"], "does not exist"),
        ("train", ["train", data / "TA-9", "-o", d], "got the directory"),
        ("train", ["train", data / "TA-9", "-o", data / "TA-9" / "manifest.json"],
         "input DATASET"),
        ("generate", [*gen, "-o", d / "no" / "t.csv"], "-o/--output"),
        ("generate", [*gen, "--plot", d / "no" / "t.png"], "--plot"),
        ("generate", [*gen, "-o", model_path], "input MODEL"),
        ("generate", [*gen, "-o", r["scene"]], "input --scene"),
        ("generate", [*gen, "-o", d / "t.csv", "--plot", d / "t.csv"], "both write"),
        ("generate", [*gen, "-o", d / "t.csv", "--samples", 2, "--plot", d / "t_sample2.csv"],
         "both write"),
        # the figure format was found by matplotlib after t.csv was written
        ("generate", [*gen, "-o", d / "t.csv", "--plot", d / "t.xyz"], "'.xyz'"),
        ("evaluate", ["evaluate", model_path, data / "RA-5", "--json", d / "no" / "e.json"],
         "--json"),
        ("evaluate", ["evaluate", model_path, data / "RA-5", "--json", model_path],
         "input MODEL"),
        ("simulate", ["simulate", "-o", d / "old.json"], "expected a directory"),
        ("simulate", ["simulate", "-o", d / "old.json" / "sim"], "expected a directory"),
        ("demo", ["demo", "--out", d / "old.json", "--serial"], "expected a directory"),
    ]
    if _has_pinocchio():
        cases += [
            ("execute", ["execute", *gen[1:], "-o", d / "no" / "q.csv"], "-o/--output"),
            ("execute", ["execute", *gen[1:], "--plot", d / "no" / "p"], "--plot"),
            ("execute", ["execute", *gen[1:], "-o", d / "q.npz", "--npz", d / "q.npz"],
             "both write"),
        ]
    before = _files(work)
    for sub, argv, words in cases:
        code, out, err = run(argv, capsys)
        assert_one_line_error(code, err, sub)
        assert words in err, err
        assert ".tmp" not in err, err
        assert out == "", f"{argv}: {out}"
    assert _files(work) == before


def test_simulate_checks_every_target_before_writing(work, capsys):
    """simulate wrote TA-9 before it found RA-5 in the way (and told the user
    to pass overwrite=True, the API's name for --force)."""
    out = work / "sim-in-the-way"
    (out / "RA-5").mkdir(parents=True)
    (out / "RA-5" / "mine.txt").write_text("keep", encoding="utf-8")
    code, _, err = run(["simulate", "-o", out, "-q"], capsys)
    assert_one_line_error(code, err, "simulate")
    assert "RA-5" in err and "--force" in err and "overwrite=True" not in err
    assert sorted(p.name for p in out.iterdir()) == ["RA-5"]
    (out / "requests.csv").mkdir()
    code, _, err = run(["simulate", "-o", out, "--force", "-q"], capsys)
    assert_one_line_error(code, err, "simulate")
    assert "requests.csv" in err
    assert sorted(p.name for p in out.iterdir()) == ["RA-5", "requests.csv"]
    assert (out / "RA-5" / "mine.txt").read_text(encoding="utf-8") == "keep"


def test_unknown_options_are_reported_by_the_subcommand(model_path, capsys):
    code, _, err = run(["inspect", model_path, "--frobnicate"], capsys)
    assert_one_line_error(code, err, "inspect")
    assert "unrecognized arguments: --frobnicate" in err
    code, _, err = run(["bogus"], capsys)
    assert code == 2 and err.startswith("rpdhmm: error: argument SUBCOMMAND")


@pytest.mark.parametrize(("option", "value", "words"), [
    ("--samples", "1000000000000", "from 0 to 1000"),
    ("--samples", "100000000000000000000", "from 0 to 1000"),
    ("--seed", str(2**64), "from 0 to 2**64 - 1"),
    ("--seed", "1" * 5000, "(5000 characters)"),
])
def test_generate_numbers_out_of_range(model_path, request_place_on, capsys, option, value,
                                       words):
    """--samples 10**12 ended in a MemoryError traceback, 10**20 in a pybind11
    signature dump; --seed 2**64 was refused by the sampler, without the option."""
    r = request_place_on
    code, out, err = run(["generate", model_path, "--scene", r["scene"], "--verb", "place-on",
                          "--trajector", r["trajector"], "--reference", r["reference"],
                          option, value], capsys)
    assert_one_line_error(code, err, "generate")
    assert f"argument {option}" in err and words in err and len(err) < 300
    assert out == ""


def test_out_of_memory_is_one_line(monkeypatch, capsys):
    def huge(args):
        raise MemoryError("std::bad_alloc")

    monkeypatch.setattr(cli, "_cmd_inspect", huge)
    code, _, err = run(["inspect", "whatever.json"], capsys)
    assert_one_line_error(code, err, "inspect")
    assert "not enough memory" in err


def test_evaluate_names_the_demonstration_that_fails(work, model_path, capsys):
    """A demonstration too short to recognise was reported without its id."""
    ds = work / "short-demo"
    scene = rpdhmm.Scene({"box": [110.0, 75.0], "cup": [250.0, 60.0]})
    rpdhmm.save_dataset(ds, [rpdhmm.Demonstration("place-on", "cup", [[250.0, 60.0]], scene,
                                                  id="one-frame")])
    code, out, err = run(["evaluate", model_path, ds], capsys)
    assert_one_line_error(code, err, "evaluate")
    assert "demonstration 'one-frame'" in err and "trajectory" in err
    assert out == ""


def test_evaluate_json_is_written_atomically(work, model_path, data, monkeypatch, capsys):
    target = work / "eval.json"
    target.write_text("old", encoding="utf-8")

    def fail(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", fail)
    code, _, err = run(["evaluate", model_path, data / "RA-5", "--json", target, "-q"], capsys)
    monkeypatch.undo()
    assert_one_line_error(code, err, "evaluate")
    assert target.read_text(encoding="utf-8") == "old"
    assert [p.name for p in work.iterdir() if p.name.startswith(".eval.json")] == []


# ----------------------------------------------------------------------------- real processes


def test_a_whole_session_in_real_processes(work, data, model_path, request_place_on):
    r = request_place_on
    traj = work / "process.csv"
    proc = run_process(["generate", model_path, "--scene", r["scene"], "--verb", "place-on",
                        "--trajector", r["trajector"], "--reference", r["reference"],
                        "-o", traj])
    assert proc.returncode == 0 and proc.stderr == ""
    proc = run_process(["recognize", model_path, "--scene", r["scene"], "--trajectory", traj])
    assert proc.returncode == 0 and "best: place-on" in proc.stdout
    proc = run_process(["inspect", model_path])
    assert proc.returncode == 0 and "place-on" in proc.stdout


def _gen_args(model_path, r) -> list:
    return ["generate", model_path, "--scene", r["scene"], "--verb", "place-on", "--trajector",
            r["trajector"], "--reference", r["reference"]]


def test_a_closed_stdout_pipe_ends_quietly(work, model_path, request_place_on):
    """`rpdhmm recognize ... | head -1` ended in "error: Broken pipe", status 2.
    Now: nothing on stderr (no message, no "Exception ignored"), status 141
    (128 + SIGPIPE, what a shell shows for other tools stopped that way)."""
    r = request_place_on
    traj = work / "pipe.csv"
    rpdhmm.write_trajectory_csv(traj, rpdhmm.Model.load(model_path).generate(
        rpdhmm.load_scene(r["scene"]), "place-on", r["trajector"], r["reference"]).trajectory)
    env = dict(os.environ, MPLBACKEND="Agg")
    for argv in (["recognize", model_path, "--scene", r["scene"], "--trajectory", traj],
                 [*_gen_args(model_path, r), "-o", "-"],
                 ["generate", "--help"]):
        read, write = os.pipe()
        os.close(read)  # the reader is gone before the first line is written
        proc = subprocess.run([sys.executable, "-m", "rpdhmm", *map(str, argv)], stdout=write,
                              stderr=subprocess.PIPE, text=True, env=env, timeout=300,
                              check=False)
        os.close(write)
        assert proc.returncode == 141, (argv, proc.returncode, proc.stderr)
        assert proc.stderr == "", (argv, proc.stderr)


def test_output_in_an_encoding_without_sigma_does_not_fail(work, model_path, request_place_on):
    """Under PYTHONIOENCODING=ascii, `generate -o` wrote the file, then exited 2
    on the "σ" of its summary."""
    out = work / "ascii.csv"
    env = dict(os.environ, PYTHONIOENCODING="ascii", MPLBACKEND="Agg")
    proc = subprocess.run([sys.executable, "-m", "rpdhmm", *map(str, _gen_args(
        model_path, request_place_on)), "-o", out], capture_output=True, env=env, timeout=300,
        check=False)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == b""
    assert b"end 1-\\u03c3" in proc.stdout
    assert out.read_text(encoding="utf-8").startswith("x,y\n")
    proc = subprocess.run([sys.executable, "-m", "rpdhmm", *map(str, _gen_args(
        model_path, request_place_on))], capture_output=True, env=env, timeout=300, check=False)
    assert proc.returncode == 0 and proc.stdout.startswith(b"x,y\n")
    assert b"end 1-\\u03c3" in proc.stderr


def test_dash_is_standard_output_for_the_text_outputs(work, model_path, data, request_place_on,
                                                      capsys, monkeypatch):
    """`-o -` wrote a file named '-'."""
    monkeypatch.chdir(work)
    gen = _gen_args(model_path, request_place_on)
    code, out, err = run([*gen, "-o", "-"], capsys)
    assert code == 0 and out.startswith("x,y\n") and "rpdhmm generate: place-on" in err
    code, out, err = run(["evaluate", model_path, data / "RA-5", "--json", "-", "-q"], capsys)
    assert code == 0, err
    assert json.loads(out)["demonstrations"] == 35 and "rpdhmm evaluate:" in err
    if _has_pinocchio():
        code, out, err = run(["execute", *gen[1:], "-o", "-", "-q"], capsys)
        assert code == 0, err
        assert out.startswith("time,") and "rpdhmm execute:" in err
    assert not os.path.lexists(work / "-")


def test_an_output_that_is_standard_output_gets_the_data_and_the_summary_goes_to_stderr(
        work, model_path, request_place_on):
    """-o /dev/stdout (here: a link to it, as in the issue's reproducer) got
    the CSV and the summary mixed."""
    link = work / "stdout-link"
    link.symlink_to("/dev/stdout")
    with open(work / "captured.txt", "w", encoding="utf-8") as fh:
        proc = subprocess.run([sys.executable, "-m", "rpdhmm", *map(str, _gen_args(
            model_path, request_place_on)), "-o", link], stdout=fh, stderr=subprocess.PIPE,
            text=True, env=dict(os.environ, MPLBACKEND="Agg"), timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    assert link.is_symlink()
    text = (work / "captured.txt").read_text(encoding="utf-8")
    assert text.startswith("x,y\n") and "rpdhmm generate" not in text
    assert "rpdhmm generate: place-on" in proc.stderr


def test_one_policy_for_every_output(work, model_path, data, request_place_on, capsys):
    """train -o replaced a model while simulate refused requests.csv without
    --force. Now every output file is replaced (keeping its mode), and only a
    data set, which is replaced whole, needs --force."""
    gen = _gen_args(model_path, request_place_on)
    old = work / "policy.csv"
    old.write_text("old\n", encoding="utf-8")
    os.chmod(old, 0o640)
    code, _, err = run([*gen, "-o", old], capsys)
    assert code == 0, err
    assert old.read_text(encoding="utf-8").startswith("x,y\n")
    assert os.stat(old).st_mode & 0o777 == 0o640
    sim = work / "policy-sim"
    sim.mkdir()
    (sim / "requests.csv").write_text("mine\n", encoding="utf-8")
    (sim / "scenes").mkdir()
    (sim / "scenes" / "mine.json").write_text("{}", encoding="utf-8")
    code, _, err = run(["simulate", "-o", sim, "-q"], capsys)
    assert code == 0, err
    assert (sim / "requests.csv").read_text(encoding="utf-8").startswith("id,verb,")
    assert (sim / "scenes" / "mine.json").read_text(encoding="utf-8") == "{}"  # not deleted
    code, _, err = run(["simulate", "-o", sim, "-q"], capsys)
    assert_one_line_error(code, err, "simulate")
    assert "TA-9" in err and "--force" in err
    parser = cli.build_parser()
    helps = {sub: parser.subcommands[sub].format_help() for sub in
             ("train", "generate", "evaluate", "execute", "simulate", "demo")}
    for sub in ("train", "generate", "evaluate", "execute"):
        assert "replaced if it exists" in helps[sub], sub
    for sub, text in helps.items():
        assert "Only\na directory that would be replaced whole needs --force" in text, sub
    assert "every file in them" in helps["simulate"]


def test_simulate_that_fails_leaves_nothing_new(work, monkeypatch, capsys):
    """A failed simulate (here the last file cannot be written) left the
    datasets and an empty folder behind."""
    def full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    out = work / "fails" / "sim"
    monkeypatch.setattr(cli, "atomic_write_text", full)
    code, _, err = run(["simulate", "-o", out, "-q"], capsys)
    monkeypatch.undo()
    assert_one_line_error(code, err, "simulate")
    assert not (work / "fails").exists()


def test_simulate_on_a_full_disk_leaves_nothing_new(full_disk, capsys):
    code, _, err = run(["simulate", "-o", full_disk / "sim", "-q"], capsys)
    assert_one_line_error(code, err, "simulate")
    assert "No space left on device" in err and str(full_disk / "sim") in err
    assert ".tmp" not in err
    assert sorted(p.name for p in full_disk.iterdir()) == ["ballast"]


def test_console_script_entry_point_is_declared():
    pyproject = Path(__file__).resolve().parents[2] / "pyproject.toml"
    if not pyproject.is_file():
        pytest.skip("not run from the source tree")
    text = pyproject.read_text(encoding="utf-8")
    section = text.split("[project.scripts]", 1)[1].split("\n[", 1)[0]
    assert 'rpdhmm = "rpdhmm.cli:main"' in section
    assert callable(cli.main)


# ----------------------------------------------------------------------------- signals
# (the commands killed in a real process: the "signals" category of badinput.py)


def test_sigterm_ends_a_command_as_an_interrupt_does(monkeypatch, capsys):
    """SIGTERM during a command: status 143, one line "terminated", and the
    handler that was there before is back afterwards."""
    def unhandled(signum, frame):  # what the test sees if main() does not handle it
        raise RuntimeError("SIGTERM reached the test's own handler")

    def busy(args):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(30)  # the handler interrupts this at once
        return 0

    monkeypatch.setattr(cli, "_cmd_inspect", busy)
    previous = signal.signal(signal.SIGTERM, unhandled)
    try:
        t0 = time.monotonic()
        code, out, err = run(["inspect", "m.json"], capsys)
        assert time.monotonic() - t0 < 20
        assert signal.getsignal(signal.SIGTERM) is unhandled
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert (code, out, err) == (143, "", "rpdhmm inspect: terminated\n")


def test_an_interrupted_training_kills_its_workers(monkeypatch, capsys, data, work):
    """The pool is stopped, not drained, when the learner is interrupted: the
    jobs still queued are not run (the command ends at once)."""
    from rpdhmm import learner

    workers = []

    def interrupted(demos, config=None, executor=None):
        executor.submit(time.sleep, 60)
        workers.extend(executor.inner._processes.values())
        raise KeyboardInterrupt

    monkeypatch.setattr(learner, "learn", interrupted)
    t0 = time.monotonic()
    code, _, err = run(["train", data / "TA-9", "-o", work / "never.json", "-q"], capsys)
    assert time.monotonic() - t0 < 20
    assert (code, err) == (130, "rpdhmm train: interrupted\n")
    assert workers and all(w.exitcode is not None for w in workers)
    assert not (work / "never.json").exists()


def test_train_scene_timing_and_generate_timing(work, capsys):
    """train --scene-timing on writes a verb's timing where its durations
    follow the distance (a reach whose moving part lasts longer for longer
    reaches); generate --timing average is the training average, scene (the
    default) follows the scene."""
    from test_timing import _reach

    rng = np.random.default_rng(3)
    demos = []
    lm = np.array([160.0, 120.0])
    for k, dist in enumerate(np.linspace(60, 200, 8)):
        ang = rng.uniform(0, 2 * np.pi)
        x = _reach(lm + dist * np.array([np.cos(ang), np.sin(ang)]), lm, rng)
        scene = rpdhmm.Scene({"obj": x[0].tolist(), "lm": lm.tolist()}, [160.0, 120.0])
        demos.append(rpdhmm.Demonstration("reach", "obj", x, scene, id=f"reach-{k}"))
    rpdhmm.save_dataset(work / "reach", demos)
    path = work / "timed.json"
    code, _, err = run(["train", work / "reach", "-o", path, "--scene-timing", "on",
                        "--states", "6", "--serial", "-q"], capsys)
    assert code == 0, err
    doc = json.loads(path.read_text(encoding="utf-8"))
    assert "timing" in doc["verbs"][0] and doc["version"] == 3
    model = rpdhmm.Model.load(path)
    vm = model.verbs["reach"]
    scene = rpdhmm.Scene({"obj": [310.0, 120.0], "lm": lm.tolist()}, [160.0, 120.0])
    rpdhmm.save_scene(work / "reach_scene.json", scene)
    for timing, frames in (("scene", vm.num_frames_in(scene, "obj", "lm")),
                           ("average", vm.num_frames)):
        out_csv = work / f"timed_{timing}.csv"
        code, _, err = run(["generate", path, "--scene", work / "reach_scene.json", "--verb",
                            "reach", "--trajector", "obj", "--reference", "lm",
                            "--timing", timing, "-o", out_csv], capsys)
        assert code == 0, err
        got = rpdhmm.read_trajectory_csv(out_csv)
        assert got.shape[0] == frames
        want = model.generate(scene, "reach", "obj", "lm", timing=timing)
        np.testing.assert_array_equal(got, want.trajectory)
    assert vm.num_frames_in(scene, "obj", "lm") > vm.num_frames  # 150 px: a long reach
    code, _, err = run(["generate", path, "--scene", work / "reach_scene.json", "--verb",
                        "reach", "--trajector", "obj", "--timing", "fast"], capsys)
    assert code == 2 and "--timing" in err


def test_train_start_frame_axes_and_inspect_says_so(work, capsys):
    """train --start-frame-axes camera keeps the start frame in the camera's
    axes (a version-5 file) and inspect says so; frame writes no field."""
    from test_start_frame_axes import _demos

    rpdhmm.save_dataset(work / "reach-along", _demos(0, 6))
    for axes in ("camera", "frame"):
        path = work / f"{axes}.json"
        code, _, err = run(["train", work / "reach-along", "-o", path, "--states", "6",
                            "--start-frame-axes", axes, "--serial", "-q"], capsys)
        assert code == 0, err
        doc = json.loads(path.read_text(encoding="utf-8"))
        assert doc["verbs"][0].get("start_frame_axes", "frame") == axes
        code, out, err = run(["inspect", path], capsys)
        assert code == 0, err
        assert ("start frame is in the camera's axes" in out) == (axes == "camera"), out
    code, _, err = run(["train", work / "reach-along", "-o", work / "x.json",
                        "--start-frame-axes", "world"], capsys)
    assert code == 2 and "--start-frame-axes" in err and "world" in err
