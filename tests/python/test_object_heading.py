"""Scene objects with an orientation: a C1 frame at such an object turns with
its heading (docs/frames.md, SPEC §9).

The synthetic verb 'put in front of' ends 150 mm in front of a shelf, along
the shelf's own x axis, whatever way the shelf faces: end = shelf + Rz(ψ)
(150, 0, 0) for the shelf's heading ψ. Only a frame that turns with the shelf
holds that end fixed.
"""

from __future__ import annotations

import hashlib
import math
import pickle

import numpy as np
import pytest

import rpdhmm
from rpdhmm import orientation as ori
from rpdhmm.frames import candidate_frames, make_frame, object_heading
from rpdhmm.learner import LearnerConfig, learn

CFG = LearnerConfig(state_counts=(6,), search_states=6)
FRONT = np.array([150.0, 0.0, 0.0])


def _rz(psi):
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _yaw(psi, pitch=0.0):
    """An object turned by psi about the vertical, then tipped by pitch about its own y."""
    c, s = math.cos(pitch), math.sin(pitch)
    tip = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    return ori.from_matrix(_rz(psi) @ tip)


def _scene(rng, psi, cup_angle=None, orientations=True):
    shelf = np.array([rng.uniform(-300, 300), rng.uniform(-300, 300), 0.0])
    a = psi + (rng.uniform(-1.2, 1.2) if cup_angle is None else cup_angle)
    r = rng.uniform(60, 120)
    cup = shelf + [r * math.cos(a), r * math.sin(a), rng.uniform(0, 50)]
    objects = {"cup": cup, "shelf": shelf}
    # two distractors behind the shelf, where the cup never goes, each anywhere
    # within 80 degrees of straight behind (placed at one angle from the heading,
    # a pair of them would carry the shelf's heading too: C6 along the shelf and a
    # distractor is then as likely as C1 turned with the heading)
    for name in ("lamp", "vase"):
        b = psi + math.pi + rng.uniform(-1.4, 1.4)
        objects[name] = shelf + rng.uniform(250, 450) * np.array([math.cos(b), math.sin(b), 0.0])
    quats = {"shelf": _yaw(psi, rng.uniform(-0.3, 0.3)),
             "lamp": _yaw(rng.uniform(-math.pi, math.pi)),
             "vase": _yaw(rng.uniform(-math.pi, math.pi))}
    return rpdhmm.Scene(objects, np.zeros(3), quats if orientations else None)


def _end(scene):
    psi = object_heading(scene.orientations["shelf"])
    return scene["shelf"] + _rz(psi) @ FRONT


def _put_in_front(rng, i, orientations=True):
    scene = _scene(rng, rng.uniform(-math.pi, math.pi))
    cup, end = scene["cup"], _end(scene)
    s = (0.5 - 0.5 * np.cos(np.linspace(0.0, np.pi, 40)))[:, None]
    path = cup + s * (end - cup) + np.array([0.0, 0.0, 80.0]) * np.sin(np.pi * s)
    path[1:] += rng.normal(0.0, 0.5, (39, 3))
    if not orientations:
        scene = rpdhmm.Scene(dict(scene.objects), scene.center)
    return rpdhmm.Demonstration("put-in-front-of", "cup", path, scene, id=f"front-{i}")


@pytest.fixture(scope="module")
def learned():
    rng = np.random.default_rng(2011)
    demos = [_put_in_front(rng, i) for i in range(8)]
    plain = [rpdhmm.Demonstration(d.verb, d.trajector, d.trajectory,
                                  rpdhmm.Scene(dict(d.scene.objects), d.scene.center), id=d.id)
             for d in demos]
    with_o = learn(demos, CFG, executor="serial")
    without = learn(plain, CFG, executor="serial")
    return demos, with_o, without


# ----------------------------------------------------------------------------- headings


def test_object_heading_is_the_yaw_of_the_objects_x_axis():
    for psi in (0.0, 0.5, math.pi / 2, 2.5, -2.0, -math.pi / 2):
        assert object_heading(_yaw(psi)) == pytest.approx(psi, abs=1e-12)
        # tipping the object about its own y or x axis keeps where its x axis points
        assert object_heading(_yaw(psi, 0.7)) == pytest.approx(psi, abs=1e-12)
        roll = ori.multiply(_yaw(psi), ori.exp_map([0.6, 0.0, 0.0]))
        assert object_heading(roll) == pytest.approx(psi, abs=1e-12)
    # q and -q are the same orientation
    assert object_heading(-_yaw(1.0)) == pytest.approx(1.0, abs=1e-12)
    # an array of quaternions gives an array
    qs = np.stack([_yaw(0.1), _yaw(-0.2)])
    np.testing.assert_allclose(object_heading(qs), [0.1, -0.2], atol=1e-12)
    assert isinstance(object_heading(_yaw(0.3)), float)
    # an x axis straight up: the heading of the y axis, turned back by 90 degrees
    up = _yaw(0.8, -math.pi / 2)
    np.testing.assert_allclose(ori.to_matrix(up)[:, 0], [0, 0, 1], atol=1e-12)
    assert object_heading(up) == pytest.approx(0.8, abs=1e-9)


def test_c1_with_a_heading_against_hand_computed_rotations():
    h = math.sqrt(3) / 2
    r30 = np.array([[h, -0.5, 0], [0.5, h, 0], [0, 0, 1]])
    ref = np.array([10.0, -20.0, 5.0])
    front = make_frame("C1", ref + r30 @ [3.0, -1.0, 2.0], ref, heading=math.pi / 6)
    np.testing.assert_allclose(front.R, r30, atol=1e-15)
    behind = make_frame("C1", ref + r30 @ [-3.0, -1.0, 2.0], ref, heading=math.pi / 6)
    np.testing.assert_allclose(behind.R, r30 @ np.diag([-1.0, 1, 1]), atol=1e-15)
    assert np.linalg.det(behind.R) == pytest.approx(-1.0)
    # in the object's axes the start is in front of it, whichever side it came from
    for f, x in ((front, [3.0, -1.0, 2.0]), (behind, [-3.0, -1.0, 2.0])):
        np.testing.assert_allclose(rpdhmm.to_intrinsic(ref + r30 @ x, f), [3.0, -1.0, 2.0],
                                   atol=1e-13)
    # without a heading (None or NaN) C1 is the world's, bit for bit
    x1 = ref + r30 @ [3.0, -1.0, 2.0]
    for none in (None, math.nan):
        assert np.array_equal(make_frame("C1", x1, ref, heading=none).R,
                              make_frame("C1", x1, ref).R)
    # C2 ignores a heading
    assert np.array_equal(make_frame("C2", x1, ref, heading=1.0).R, make_frame("C2", x1, ref).R)
    frames = candidate_frames("C1", x1, np.stack([ref, ref]), headings=[math.pi / 6, math.nan])
    np.testing.assert_allclose(frames[0].R, r30, atol=1e-15)
    assert np.array_equal(frames[1].R, make_frame("C1", x1, ref).R)


def test_orientation_relative_to_a_turned_frame_is_relative_to_the_object():
    # orientation_to_frame uses the frame's R, so with a heading an orientation
    # becomes relative to the object's axes (mirrored when the frame is)
    rng = np.random.default_rng(4)
    q_rel = ori.exp_map(rng.normal(size=3))
    for psi, side in ((0.4, 1.0), (2.0, -1.0)):
        ref = np.array([1.0, 2.0, 0.0])
        f = make_frame("C1", ref + _rz(psi) @ [side * 5.0, 1.0, 0.0], ref, heading=psi)
        world = ori.orientation_to_world(q_rel, f)
        back = ori.orientation_to_frame(world, f)
        assert ori.angle_between(back, q_rel) < 1e-9
        if side > 0:  # not mirrored: R_q = Rz(psi) R_rel
            np.testing.assert_allclose(ori.to_matrix(world), _rz(psi) @ ori.to_matrix(q_rel),
                                       atol=1e-12)


# ----------------------------------------------------------------------------- scenes and files


def test_scene_orientations_are_checked_kept_and_saved(tmp_path):
    q = np.array([1.0, 0.0, 0.0, 1e-7])  # |q| 1 + 5e-15: stored renormalised
    s = rpdhmm.Scene({"cup": [1.0, 2, 3], "box": [4.0, 5, 6]}, [0.0, 0, 0], {"box": q})
    assert list(s.orientations) == ["box"]
    assert np.linalg.norm(s.orientations["box"]) == pytest.approx(1.0, abs=1e-15)
    assert s.orientation("box") is s.orientations["box"] and s.orientation("cup") is None
    with pytest.raises(TypeError):
        s.orientations["cup"] = q
    with pytest.raises(ValueError):
        s.orientations["box"][0] = 0.0
    plain = rpdhmm.Scene({"cup": [1.0, 2, 3], "box": [4.0, 5, 6]}, [0.0, 0, 0])
    assert len(plain.orientations) == 0 and "orientations" not in plain.to_dict()
    assert s != plain and s == pickle.loads(pickle.dumps(s))
    moved = s.replace_object("cup", [0.0, 0, 0])
    assert np.array_equal(moved.orientations["box"], s.orientations["box"])
    assert s.to_dict()["orientations"] == {"box": [float(v) for v in s.orientations["box"]]}
    rpdhmm.save_scene(tmp_path / "scene.json", s)
    assert rpdhmm.load_scene(tmp_path / "scene.json") == s
    rpdhmm.save_scene(tmp_path / "plain.json", plain)
    assert "orientations" not in (tmp_path / "plain.json").read_text()
    # the trajector is added to the scene at x(0) and the orientations stay
    d = rpdhmm.Demonstration("v", "cup", np.zeros((5, 3)), rpdhmm.Scene(
        {"box": [4.0, 5, 6], "lid": [1.0, 1, 1]}, [0.0, 0, 0], {"box": q}), id="d")
    assert d.reference_orientations().keys() == d.reference_candidates().keys()
    assert d.reference_orientations()["lid"] is None and d.reference_orientations()["x0"] is None
    assert np.array_equal(d.reference_orientations()["box"], s.orientations["box"])
    rpdhmm.save_dataset(tmp_path / "ds", [d])
    assert rpdhmm.load_dataset(tmp_path / "ds") == [d]
    manifest = (tmp_path / "ds" / "manifest.json").read_text()
    assert '"orientations"' in manifest


def test_datasets_without_orientations_are_written_as_before(tmp_path):
    d = rpdhmm.Demonstration("v", "cup", np.zeros((5, 3)),
                             rpdhmm.Scene({"box": [4.0, 5, 6]}, [0.0, 0, 0]), id="d")
    rpdhmm.save_dataset(tmp_path / "ds", [d])
    text = (tmp_path / "ds" / "manifest.json").read_text()
    assert "orientations" not in text
    assert list(rpdhmm.load_dataset(tmp_path / "ds")[0].scene.orientations) == []


# ----------------------------------------------------------------------------- learning


def test_put_in_front_is_learned_in_the_shelfs_turned_c1(learned):
    demos, (models, reports), _ = learned
    vm, report = models["put-in-front-of"], reports["put-in-front-of"]
    assert report.chosen_type == "C1"
    assert report.references == ["shelf"] * len(demos)
    assert vm.object_heading
    # a new scene, a new heading, a start from another side of the shelf
    rng = np.random.default_rng(99)
    for psi, a in ((2.4, 0.9), (-1.1, -1.0), (0.3, 0.0)):
        scene = _scene(rng, psi, cup_angle=a)
        g = vm.generate(scene, "cup", "shelf")
        assert np.linalg.norm(g.trajectory[-1] - _end(scene)) < 5.0
        np.testing.assert_allclose(g.trajectory[1], scene["cup"], atol=0.5)


def test_without_the_orientations_generation_misses_by_far_more(learned):
    _, (models, _), (plain_models, plain_reports) = learned
    assert not plain_models["put-in-front-of"].object_heading
    rng = np.random.default_rng(99)
    errors, plain_errors = [], []
    for psi, a in ((2.4, 0.9), (-1.1, -1.0), (0.3, 0.0)):
        scene = _scene(rng, psi, cup_angle=a)
        errors.append(np.linalg.norm(
            models["put-in-front-of"].generate(scene, "cup", "shelf").trajectory[-1]
            - _end(scene)))
        ref = "shelf" if plain_reports["put-in-front-of"].chosen_type in ("C1", "C2") else None
        g = plain_models["put-in-front-of"].generate(scene, "cup", ref)
        plain_errors.append(np.linalg.norm(g.trajectory[-1] - _end(scene)))
    assert max(errors) < 5.0
    assert np.mean(plain_errors) > 40.0 and np.mean(plain_errors) > 10 * np.mean(errors)


def test_a_model_learned_without_orientations_ignores_them(learned):
    demos, _, (plain_models, _) = learned
    vm = plain_models["put-in-front-of"]
    d = demos[0]
    bare = rpdhmm.Scene(dict(d.scene.objects), d.scene.center)
    assert vm.score_references(d.scene, "cup", d.trajectory) == \
        vm.score_references(bare, "cup", d.trajectory)
    ref = "shelf" if vm.type in ("C1", "C2") else None
    assert np.array_equal(vm.generate(d.scene, "cup", ref).trajectory,
                          vm.generate(bare, "cup", ref).trajectory)


def test_recognition_uses_the_references_heading(learned):
    _, (models, _), _ = learned
    vm = models["put-in-front-of"]
    rng = np.random.default_rng(5)
    scene = _scene(rng, -2.2, cup_angle=0.4)
    x = vm.generate(scene, "cup", "shelf").trajectory
    scores = vm.score_references(scene, "cup", x)
    assert max(scores, key=scores.get) == "shelf"
    # the same motion with the shelf facing another way fits far worse
    turned = rpdhmm.Scene(dict(scene.objects), scene.center,
                          {**scene.orientations, "shelf": _yaw(-2.2 + 1.0)})
    assert vm.score_references(turned, "cup", x)["shelf"] < scores["shelf"] - 1.0
    assert rpdhmm.Model(models).recognize(scene, x, "cup")[0].reference == "shelf"


def test_the_model_file_keeps_object_heading(learned, tmp_path):
    _, (models, _), (plain_models, _) = learned
    rpdhmm.Model(models).save(tmp_path / "m.json")
    back = rpdhmm.Model.load(tmp_path / "m.json")["put-in-front-of"]
    assert back.object_heading
    assert models["put-in-front-of"].to_dict()["object_heading"] is True
    assert "object_heading" not in plain_models["put-in-front-of"].to_dict()
    rng = np.random.default_rng(7)
    scene = _scene(rng, 1.3)
    assert np.array_equal(back.generate(scene, "cup", "shelf").trajectory,
                          models["put-in-front-of"].generate(scene, "cup", "shelf").trajectory)


def test_the_command_line_reads_object_orientations_from_the_scene_file(learned, tmp_path,
                                                                        capsys):
    from rpdhmm import cli

    _, (models, _), _ = learned
    model, scene_file, out = tmp_path / "m.json", tmp_path / "scene.json", tmp_path / "g.csv"
    rpdhmm.Model(models).save(model)
    scene = _scene(np.random.default_rng(8), -0.7, cup_angle=0.5)
    rpdhmm.save_scene(scene_file, scene)
    assert cli.main(["generate", str(model), "--scene", str(scene_file), "--verb",
                     "put-in-front-of", "--trajector", "cup", "--reference", "shelf", "-o",
                     str(out)]) == 0
    x = rpdhmm.read_trajectory_csv(out)
    assert np.linalg.norm(x[-1] - _end(scene)) < 5.0
    assert cli.main(["inspect", str(model)]) == 0
    assert "put-in-front-of: the frame turns with the reference object's heading" in \
        capsys.readouterr().out


def test_a_pose_verb_learns_its_orientation_relative_to_the_shelf():
    # the cup ends in front of the shelf turned to face it (yaw psi + pi),
    # from a start yaw that varies: relative to the shelf's heading the end is fixed
    rng = np.random.default_rng(12)

    def demo(i):
        d = _put_in_front(rng, i)
        psi = object_heading(d.scene.orientations["shelf"])
        q0 = _yaw(rng.uniform(-math.pi, math.pi))
        q1 = ori.align_hemisphere(_yaw(psi + math.pi), q0)
        v = ori.log_map(ori.multiply(ori.inverse(q0), q1))
        s = 0.5 - 0.5 * np.cos(np.linspace(0.0, np.pi, d.T))
        q = ori.multiply(q0, ori.exp_map(s[:, None] * v))
        return rpdhmm.Demonstration(d.verb, d.trajector, d.trajectory, d.scene, id=d.id,
                                    orientation=q)

    # the start yaw spans the whole circle: relative to the start the end turn
    # does too, so the learner must keep the orientation relative to the frame
    # (the likelier coordinates are the start's, tight where generation is given)
    models, reports = learn([demo(i) for i in range(8)], CFG, executor="serial")
    vm = models["put-in-front-of"]
    assert reports["put-in-front-of"].chosen_type == "C1" and vm.object_heading
    assert vm.orientation_relative_to == "frame"
    assert reports["put-in-front-of"].type_scores["C1"].orientation_relative_to == "frame"
    scene = _scene(rng, 1.9, cup_angle=-0.5)
    g = vm.generate(scene, "cup", "shelf", orientation=_yaw(0.2))
    assert np.linalg.norm(g.trajectory[-1] - _end(scene)) < 5.0
    assert math.degrees(ori.angle_between(g.orientation[-1], _yaw(1.9 + math.pi))) < 5.0
    np.testing.assert_allclose(np.linalg.norm(g.orientation, axis=1), 1.0, atol=1e-12)


# ----------------------------------------------------------------------------- the old bits


def _h(*arrays):
    """A hash of the values rounded to 8 significant digits: the native build
    differs in the last bits between CPUs (FMA, vector width), not in these."""
    d = hashlib.sha256()
    for a in arrays:
        a = np.asarray(a, dtype=float).ravel()
        d.update(",".join(f"{v:.7e}" for v in (a + 0.0)).encode())
    return d.hexdigest()[:16]


def _bits():
    """Frames, features and a learned 3-D verb of scenes without orientations."""
    out = {}
    rng = np.random.default_rng(14)
    for m in (2, 3):
        x = np.cumsum(rng.normal(size=(40, m)), 0) * 5 + 100
        xi = rpdhmm.features(x)
        cands = np.vstack([rng.uniform(50, 150, (5, m)), x[0], np.full(m, 120.0)])
        center = np.full(m, 120.0)
        for t in ("C1", "C2", "C3", "C4"):
            cf = rpdhmm.candidate_features(xi, t, x[0], cands, center)
            out[f"features-{m}d-{t}"] = _h(cf.features, cf.valid)
            fr = candidate_frames(t, x[0], cands, center)
            out[f"frames-{m}d-{t}"] = _h(*[f.R for f in fr], *[f.origin for f in fr])
    x = np.cumsum(rng.normal(size=(40, 3)), 0) * 5 + 100
    q = ori.exp_map(np.cumsum(rng.normal(0, 0.05, (40, 3)), 0))
    cands = np.vstack([rng.uniform(50, 150, (4, 3)), x[0], np.full(3, 120.0)])
    for t in ("C1", "C2", "C3", "C4"):
        cf = rpdhmm.frames.candidate_pose_features(rpdhmm.features(x), q, t, x[0], cands,
                                                   q[0], np.full(3, 120.0))
        out[f"pose-{t}"] = _h(cf.features)
    demos = []
    for i in range(6):
        box = rng.uniform(-200, 200, 3) * [1, 1, 0]
        cup = box + [rng.choice([-1, 1]) * rng.uniform(80, 150), rng.uniform(-200, 200), 0]
        other = rng.uniform(-300, 300, 3) * [1, 1, 0]
        s = 0.5 - 0.5 * np.cos(np.linspace(0, np.pi, 40))[:, None]
        end = box + [-40 * np.sign(cup[0] - box[0]), 0, 50]
        path = cup + s * (end - cup) + [0, 0, 60] * np.sin(np.pi * s)
        path[1:] += rng.normal(0, 0.5, (39, 3))
        sc = rpdhmm.Scene({"cup": cup, "box": box, "ball": other}, center=np.zeros(3))
        demos.append(rpdhmm.Demonstration("on", "cup", path, sc, id=f"d{i}"))
    models, reports = learn(demos, CFG, executor="serial")
    vm = models["on"]
    out["learned-type"] = vm.type + ":" + ",".join(reports["on"].references)
    sc = rpdhmm.Scene({"cup": [150.0, 30, 0], "box": [20.0, -10, 0], "ball": [0, 200.0, 0]},
                      center=np.zeros(3))
    g = vm.generate(sc, "cup", "box", pin="frame")
    out["generated"] = _h(g.trajectory, g.covariance)
    rec = rpdhmm.Model(models).recognize(sc, demos[0].trajectory, "cup")
    out["recognize"] = _h([r.loglik_per_frame for r in rec])
    c1, _ = learn(demos, LearnerConfig(state_counts=(6,), search_states=6, types=("C1",)),
                  executor="serial")
    g = c1["on"].generate(sc, "cup", "box", pin="frame")
    out["generated-C1"] = _h(g.trajectory, g.covariance)
    out["recognize-C1"] = _h(list(c1["on"].score_references(sc, "cup", demos[1].trajectory)
                                  .values()))
    return out


#: _bits() as computed before object orientations existed (the values, to 8
#: significant digits)
BITS_BEFORE = {
    "features-2d-C1": "810a95e61f3a0cd7",
    "features-2d-C2": "54cdcbc95dd1b845",
    "features-2d-C3": "adc5c6ba74a505b3",
    "features-2d-C4": "2c386ddc320f3f7d",
    "features-3d-C1": "abfc2753b479c587",
    "features-3d-C2": "bcfba5c8cb3c4b6e",
    "features-3d-C3": "0ea34177b7848f31",
    "features-3d-C4": "a2bdf6f982a16adc",
    "frames-2d-C1": "e9faaf9482ecfcbd",
    "frames-2d-C2": "736988f278d319e5",
    "frames-2d-C3": "72b2f235acff937f",
    "frames-2d-C4": "6c16ba229f253083",
    "frames-3d-C1": "2125307138a0429b",
    "frames-3d-C2": "6863e219751029a5",
    "frames-3d-C3": "0f5167a3ae24f0c8",
    "frames-3d-C4": "2b60f3e98323dc8f",
    "generated": "ed5641e158ce0285",
    "generated-C1": "ead2ed0f0b62d758",
    "learned-type": "C2:ball,box,box,box,box,box",
    "pose-C1": "0d28556cb65c18bd",
    "pose-C2": "88a9f70f54a3cd6b",
    "pose-C3": "a07226ddda8d95fd",
    "pose-C4": "4b131e336354bed3",
    "recognize": "4e7fb96069858fad",
    "recognize-C1": "7eeda85d8329d374",
}


def test_frames_features_and_learning_without_orientations_keep_their_bits():
    assert _bits() == BITS_BEFORE
