"""Unit quaternions and their tangent space (rpdhmm.orientation, SPEC §9),
against hand-computed rotations and matrix algebra."""

from __future__ import annotations

import math

import numpy as np
import pytest

import rpdhmm
from rpdhmm import orientation as ori

RNG = np.random.default_rng(7)


def _random_quaternions(n: int) -> np.ndarray:
    q = RNG.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_a_quarter_turn_about_z_by_hand():
    q = np.array([math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)])
    np.testing.assert_allclose(ori.to_matrix(q), _rot_z(math.pi / 2), atol=1e-15)
    np.testing.assert_allclose(ori.log_map(q), [0.0, 0.0, math.pi / 2], atol=1e-15)
    np.testing.assert_allclose(ori.exp_map([0.0, 0.0, math.pi / 2]), q, atol=1e-15)
    np.testing.assert_allclose(ori.from_matrix(_rot_z(math.pi / 2)), q, atol=1e-15)


def test_the_product_composes_like_the_matrices():
    a, b = _random_quaternions(50), _random_quaternions(50)
    np.testing.assert_allclose(ori.to_matrix(ori.multiply(a, b)),
                               ori.to_matrix(a) @ ori.to_matrix(b), atol=1e-14)
    np.testing.assert_allclose(ori.multiply(a, ori.inverse(a)),
                               np.tile([1.0, 0, 0, 0], (50, 1)), atol=1e-15)


@pytest.mark.parametrize("scale", [1e-12, 1e-7, 1e-3, 1.0, 2.0, 3.1])
def test_log_undoes_exp(scale):
    v = RNG.normal(size=(200, 3))
    v *= scale / np.linalg.norm(v, axis=1, keepdims=True)
    q = ori.exp_map(v)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(ori.log_map(q), v, rtol=1e-12, atol=1e-15 * scale + 1e-300)
    assert np.all(q[:, 0] >= 0.0)


def test_the_double_cover_gives_one_rotation_vector():
    q = _random_quaternions(100)
    np.testing.assert_allclose(ori.log_map(q), ori.log_map(-q), atol=1e-14)
    assert np.all(np.linalg.norm(ori.log_map(q), axis=1) <= math.pi + 1e-12)


def test_the_matrix_round_trip_on_every_branch():
    q = _random_quaternions(400)
    # Shepperd's four branches: near 180° about each axis, and near identity
    q = np.vstack([q, [[1e-9, 1, 0, 0], [1e-9, 0, 1, 0], [1e-9, 0, 0, 1], [1, 0, 0, 0]]])
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    back = ori.from_matrix(ori.to_matrix(q))
    np.testing.assert_allclose(ori.align_hemisphere(back, q), q, atol=1e-13)


def test_hemisphere_alignment_flips_only_the_far_half():
    ref = np.array([1.0, 0, 0, 0])
    q = np.array([[0.6, 0.8, 0, 0], [-0.6, 0.8, 0, 0], [-1.0, 0, 0, 0]])
    out = ori.align_hemisphere(q, ref)
    np.testing.assert_array_equal(out, [[0.6, 0.8, 0, 0], [0.6, -0.8, 0, 0], [1.0, 0, 0, 0]])


def test_the_geodesic_angle_is_exact_for_tiny_and_large_angles():
    q = _random_quaternions(20)
    for angle in (1e-10, 1e-5, 0.3, 2.0, math.pi - 1e-6):
        other = ori.multiply(q, ori.exp_map([angle, 0.0, 0.0]))
        # |other| rounds to 1 within 1e-16: that is the absolute error left
        np.testing.assert_allclose(ori.angle_between(q, other), angle, rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(ori.angle_between(q, -other), angle, rtol=1e-9, atol=1e-15)


def test_the_karcher_mean_of_a_symmetric_spread_is_its_centre():
    mu = _random_quaternions(1)[0]
    v = RNG.normal(size=(10, 3)) * 0.4
    spread = ori.multiply(mu, ori.exp_map(np.vstack([v, -v])))
    spread[::3] *= -1.0  # the double cover must not move the mean
    mean = ori.karcher_mean(spread)
    np.testing.assert_allclose(ori.align_hemisphere(mean, mu), mu, atol=1e-12)
    # the tangent vectors about the mean sum to zero (its defining property)
    tangent = ori.log_map(ori.multiply(ori.inverse(mean), ori.align_hemisphere(spread, mean)))
    np.testing.assert_allclose(tangent.sum(axis=0), 0.0, atol=1e-12)


def test_rotations_up_to_the_stated_limit_round_trip_through_the_tangent_space():
    mu = _random_quaternions(1)[0]
    axes = RNG.normal(size=(100, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.linspace(0.0, math.radians(120.0), 100)
    q = ori.multiply(mu, ori.exp_map(axes * angles[:, None]))
    v = ori.log_map(ori.multiply(ori.inverse(mu), ori.align_hemisphere(q, mu)))
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), angles, atol=1e-12)
    back = ori.multiply(mu, ori.exp_map(v))
    np.testing.assert_allclose(ori.angle_between(back, q), 0.0, atol=1e-7)
    assert ori.tangent_spread(q, mu) == pytest.approx(math.radians(120.0), rel=1e-12)


def _frame(kind: str, start, ref=(0.0, 0.0, 0.0)):
    return rpdhmm.make_frame(kind, np.asarray(start, float), np.asarray(ref, float),
                             np.zeros(3))


def test_an_orientation_in_a_turned_frame_by_hand():
    # C2 with the start on the world's +y axis from the reference: x' = +y, the
    # second axis the vertical z, the third x' × z = +x (SPEC §9)
    frame = _frame("C2", [0.0, 2.0, 0.0])
    R = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    np.testing.assert_allclose(frame.R, R, atol=1e-15)
    identity = np.array([1.0, 0, 0, 0])
    rel = ori.orientation_to_frame(identity, frame)
    np.testing.assert_allclose(ori.to_matrix(rel), R.T, atol=1e-15)
    # a quarter turn about the world's z is, in this frame, a quarter turn about y'
    quarter = ori.exp_map([0.0, 0.0, math.pi / 2])
    np.testing.assert_allclose(ori.log_map(ori.multiply(ori.orientation_to_frame(quarter, frame),
                                                        ori.inverse(rel))),
                               [0.0, math.pi / 2, 0.0], atol=1e-15)
    np.testing.assert_allclose(ori.orientation_to_world(rel, frame), identity, atol=1e-15)


def test_mirrored_demonstrations_give_the_same_relative_orientation():
    # C1 flips x when the start lies at negative x: a motion and its mirror image
    # (x -> -x, orientation M R M) are the same verb in their frames
    M = np.diag([-1.0, 1.0, 1.0])
    q = _random_quaternions(30)
    mirrored = ori.from_matrix(M @ ori.to_matrix(q) @ M)
    right, left = _frame("C1", [1.0, 0.5, 0.2]), _frame("C1", [-1.0, 0.5, 0.2])
    assert np.linalg.det(right.R) > 0 > np.linalg.det(left.R)
    a = ori.orientation_to_frame(q, right)
    b = ori.orientation_to_frame(mirrored, left)
    np.testing.assert_allclose(ori.align_hemisphere(b, a), a, atol=1e-14)
    np.testing.assert_allclose(ori.align_hemisphere(ori.orientation_to_world(b, left), mirrored),
                               mirrored, atol=1e-14)


def test_relative_to_the_start_is_the_turn_since_it_in_the_frames_axes():
    # the object starts at any orientation and turns 30° about the world's z:
    # in a turned C2 frame (z stays its second axis y') the turn is 30° about y';
    # in a mirrored C1 frame it is the mirror image, -30° about z
    identity = np.array([1.0, 0, 0, 0])
    turn = ori.exp_map([0.0, 0.0, math.radians(30.0)])
    start = ori.exp_map([0.3, -0.2, 1.1])
    q = np.stack([start, ori.multiply(turn, start)])
    c2 = _frame("C2", [0.0, 2.0, 0.0])
    rel = ori.orientation_to_frame(q, c2, start)
    np.testing.assert_allclose(ori.align_hemisphere(rel[0], identity), identity, atol=1e-15)
    np.testing.assert_allclose(ori.log_map(rel[1]), [0.0, math.radians(30.0), 0.0], atol=1e-15)
    left = _frame("C1", [-1.0, 0.5, 0.2])
    assert np.linalg.det(left.R) < 0
    np.testing.assert_allclose(ori.log_map(ori.orientation_to_frame(q, left, start)[1]),
                               [0.0, 0.0, -math.radians(30.0)], atol=1e-15)
    # C3 keeps the world's axes: the turn itself, whatever the start
    c3 = _frame("C3", [1.0, 2.0, 0.5])
    np.testing.assert_allclose(ori.log_map(ori.orientation_to_frame(q, c3, start)[1]),
                               [0.0, 0.0, math.radians(30.0)], atol=1e-15)


@pytest.mark.parametrize("kind", ["C1", "C2", "C3", "C4"])
def test_frame_round_trip_relative_to_the_start(kind):
    q = _random_quaternions(50)
    for start in ([1.0, 2.0, 0.5], [-1.0, -2.0, 0.3]):
        frame = _frame(kind, start, ref=(0.3, -0.4, 0.1))
        rel = ori.orientation_to_frame(q, frame, q[7])
        back = ori.orientation_to_world(rel, frame, q[7])
        np.testing.assert_allclose(ori.align_hemisphere(back, q), q, atol=1e-14)
    with pytest.raises(ValueError, match=r"argument 'start': expected one unit quaternion"):
        ori.orientation_to_frame(q, frame, q[:2])


@pytest.mark.parametrize("kind", ["C1", "C2", "C3", "C4"])
def test_frame_round_trip(kind):
    q = _random_quaternions(50)
    for start in ([1.0, 2.0, 0.5], [-1.0, -2.0, 0.3]):
        frame = _frame(kind, start, ref=(0.3, -0.4, 0.1))
        back = ori.orientation_to_world(ori.orientation_to_frame(q, frame), frame)
        np.testing.assert_allclose(ori.align_hemisphere(back, q), q, atol=1e-14)


@pytest.mark.parametrize("value, message", [
    ([1.0, 0.0, 0.0], r"expected quaternions \(w, x, y, z\) along the last axis.*got shape \(3,\)"),
    ([[1.0, 0, 0, 0], [2.0, 0, 0, 0]], r"expected unit quaternions.*got \|q\| = 2 at index \(1,\)"),
    ([float("nan"), 0, 0, 0], r"expected finite values"),
    ("1 0 0 0", r"expected an array of real numbers"),
])
def test_bad_quaternions_are_refused(value, message):
    with pytest.raises((ValueError, TypeError), match=r"rpdhmm.orientation_to_frame: argument 'q': "
                       + message):
        ori.orientation_to_frame(value, _frame("C3", [1.0, 0, 0]))


def test_bad_frames_and_matrices_are_refused():
    with pytest.raises(TypeError, match=r"argument 'frame': expected an rpdhmm.Frame"):
        ori.orientation_to_world([1.0, 0, 0, 0], np.eye(3))
    frame2d = rpdhmm.make_frame("C3", np.zeros(2), np.ones(2), np.zeros(2))
    with pytest.raises(ValueError, match=r"expected a 3-D frame \(R of shape \(3, 3\)\), got R of "
                       r"shape \(2, 2\)"):
        ori.orientation_to_frame([1.0, 0, 0, 0], frame2d)
    with pytest.raises(ValueError,
                       match=r"argument 'R': expected proper rotation matrices.*det -1"):
        ori.from_matrix(np.diag([-1.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match=r"argument 'q': expected at least one quaternion"):
        ori.karcher_mean(np.zeros((0, 4)))
