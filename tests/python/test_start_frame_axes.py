"""The start frame's axes (``LearnerConfig.start_frame_axes``, docs/constraints.md):
the per-state positions relative to the start in the verb's frame's axes or
in the camera's.

The synthetic verb 'reach along' leaves a fixed start the same way in the
image (straight up) and arrives at a target along the target's heading, as
pbdlib's reach_target does: the target's frame turns from scene to scene, the
early motion does not turn with it.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

import rpdhmm
from rpdhmm.evaluation import generation_error
from rpdhmm.frames import heading_orientation, make_frame, reference_heading
from rpdhmm.learner import LearnerConfig, learn
from rpdhmm.model import Model, ModelFormatError

CFG = LearnerConfig(state_counts=(6,), search_states=6)


def _reach(rng, start, target, psi, n=60):
    """A cubic Bezier from ``start`` (leaving upward) to just in front of
    ``target`` (arriving along the heading ``psi``) on a minimum-jerk time
    law, with tracking noise."""
    s = np.linspace(0.0, 1.0, n)
    s = 10 * s**3 - 15 * s**4 + 6 * s**5
    heading = np.array([math.cos(psi), math.sin(psi)])
    end = target + 12.0 * heading  # just in front of the target
    p1 = start + np.array([rng.normal(0, 3), 100.0 + rng.normal(0, 5)])
    p2 = end - 50.0 * heading
    b = ((1 - s) ** 3)[:, None] * start + (3 * (1 - s) ** 2 * s)[:, None] * p1 \
        + (3 * (1 - s) * s**2)[:, None] * p2 + (s**3)[:, None] * end
    return b + rng.normal(0, 0.5, b.shape)


def _scene_and_path(rng):
    start = np.array([160.0, 30.0]) + rng.normal(0, 2, 2)
    a = rng.uniform(math.radians(60), math.radians(120))
    target = start + rng.uniform(130, 170) * np.array([math.cos(a), math.sin(a)])
    psi = rng.uniform(-math.pi, math.pi)
    objects = {"hand": start, "target": target}
    turns = {"target": heading_orientation(psi)}
    for name, where in (("cup", (300.0, 20.0)), ("box", (20.0, 20.0))):
        objects[name] = np.array(where) + rng.normal(0, 8, 2)
        turns[name] = heading_orientation(rng.uniform(-math.pi, math.pi))
    path = _reach(rng, start, target, psi)
    objects["hand"] = path[0]
    return rpdhmm.Scene(objects, None, turns), path


def _demos(seed, n):
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        scene, path = _scene_and_path(rng)
        out.append(rpdhmm.Demonstration("reach-along", "hand", path, scene, id=f"r{k}"))
    return out


@pytest.fixture(scope="module")
def learned():
    """The verb learned with the start frame in the camera's axes and in the frame's."""
    demos = _demos(0, 9)
    out = [learn(demos, config=dataclasses.replace(CFG, start_frame_axes=axes),
                 executor="serial")[0]["reach-along"] for axes in ("camera", "frame")]
    return out[0], out[1], _demos(1, 6)


def test_the_axes_change_the_start_frame_only(learned):
    camera, frame, _ = learned
    # a frame that turns from scene to scene (the target's direction from the start)
    assert camera.type == frame.type and camera.type in ("C1", "C2")
    assert (camera.start_frame_axes, frame.start_frame_axes) == ("camera", "frame")
    np.testing.assert_array_equal(camera.hmm.means_, frame.hmm.means_)
    np.testing.assert_array_equal(camera.hmm.covars_, frame.hmm.covars_)
    assert not np.allclose(camera.start_frame[0], frame.start_frame[0])


def _loo_d(demos, config):
    errors = []
    for k, d in enumerate(demos):
        models, _ = learn(demos[:k] + demos[k + 1:], config=config, executor="serial")
        (vm,) = models.values()
        errors.append(generation_error(d.trajectory,
                                       vm.generate(d.scene, d.trajector, "target").trajectory))
    return float(np.mean(errors))


@pytest.mark.shared_data
def test_reach_target_takes_the_cameras_axes_and_generates_better(shared_data_dir):
    """pbdlib's reach_target: the target turned in every scene, the start fixed
    and left the same way in the image; auto keeps the camera's axes, whole
    and in every leave-one-out fold, and D is lower than with the frame's."""
    from rpdhmm.experiments.external import load_external

    demos = list(load_external("reach_target", shared_data_dir, placement="easy").demonstrations)
    models, _ = learn(demos, executor="serial")
    (vm,) = models.values()
    assert (vm.type, vm.object_heading, vm.start_frame_axes) == ("C1", True, "camera")
    fast = LearnerConfig(state_counts=(10,))  # the folds without the state-count search
    auto = _loo_d(demos, fast)
    frame = _loo_d(demos, dataclasses.replace(fast, start_frame_axes="frame"))
    assert auto < frame, (auto, frame)


def test_a_camera_start_frame_is_the_frame_one_turned_into_each_scene(learned):
    """Generation turns the camera-axes Gaussians into the scene's frame:
    the same as a model whose start frame was turned by hand for that scene."""
    auto, _, tests = learned
    d = tests[0]
    x_traj = np.asarray(d.scene["hand"])
    frame = make_frame(auto.type, x_traj, d.scene["target"],
                       heading=reference_heading(d.scene, "target") if auto.object_heading
                       else None)
    R = np.asarray(frame.R)
    assert not np.allclose(R, np.eye(2))
    sm, sc = auto.start_frame
    by_hand = rpdhmm.model.VerbModel(
        auto.verb, auto.type, auto.hmm, auto.windows, auto.training,
        (sm @ R, R.T @ sc @ R), object_heading=auto.object_heading, start_step=auto.start_step)
    np.testing.assert_allclose(auto.generate(d.scene, "hand", "target").trajectory,
                               by_hand.generate(d.scene, "hand", "target").trajectory,
                               rtol=0, atol=1e-9)


def test_the_paper_verbs_keep_their_frames_axes():
    from rpdhmm.experiments.demonstrator import make_experiment

    models, _ = learn(make_experiment(0).training(9), executor="serial")
    assert {v: m.start_frame_axes for v, m in models.items()} == {v: "frame" for v in models}


def test_model_file_holds_the_axes_and_needs_version_5(learned, tmp_path):
    auto, frame, tests = learned
    path = tmp_path / "m.json"
    Model([auto]).save(path)
    doc = json.loads(path.read_text())
    assert doc["version"] == 5 and doc["verbs"][0]["start_frame_axes"] == "camera"
    back = Model.load(path)["reach-along"]
    d = tests[1]
    np.testing.assert_array_equal(back.generate(d.scene, "hand", "target").trajectory,
                                  auto.generate(d.scene, "hand", "target").trajectory)
    # a frame-axes verb writes no field; its version stays what the rest needs
    Model([frame]).save(path)
    doc = json.loads(path.read_text())
    assert "start_frame_axes" not in doc["verbs"][0]
    assert doc["version"] == (5 if frame.object_heading else 2)

    Model([auto]).save(path)
    doc = json.loads(path.read_text())
    doc["version"] = 4
    path.write_text(json.dumps(doc))
    with pytest.raises(ModelFormatError, match=r"'version': expected 5 or more.*verbs\[0\]"):
        Model.load(path)
    doc["version"] = 5
    doc["verbs"][0]["start_frame_axes"] = "world"
    path.write_text(json.dumps(doc))
    with pytest.raises(ModelFormatError, match=r"'start_frame_axes': expected one of frame, "
                                               r"camera.*got a string \"world\""):
        Model.load(path)
    doc["verbs"][0]["start_frame_axes"] = "camera"
    del doc["verbs"][0]["start_frame"]
    path.write_text(json.dumps(doc))
    with pytest.raises(ModelFormatError, match="not 'camera' without a 'start_frame'"):
        Model.load(path)


def test_a_bad_axes_name_is_refused():
    with pytest.raises(ValueError, match=r"start_frame_axes.*'auto', 'frame', 'camera'.*'world'"):
        LearnerConfig(start_frame_axes="world")
