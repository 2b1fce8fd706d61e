import numpy as np
import pytest

from rpdhmm.evaluation import generation_error, resample


def test_resample_keeps_end_points_and_lines():
    x = np.column_stack([np.linspace(0, 10, 11), np.linspace(5, -5, 11)])
    y = resample(x, 21)
    np.testing.assert_allclose(y[[0, -1]], x[[0, -1]])
    np.testing.assert_allclose(y[:, 0], np.linspace(0, 10, 21), atol=1e-12)


def test_generation_error_is_mean_euclidean_distance():
    demo = np.zeros((4, 2))
    gen = np.array([[3.0, 4.0]] * 4)
    assert generation_error(demo, gen) == pytest.approx(5.0)
    assert generation_error(demo, demo) == 0.0


def test_generation_error_resamples_the_generated_trajectory():
    demo = np.column_stack([np.linspace(0, 1, 50), np.zeros(50)])
    gen = np.column_stack([np.linspace(0, 1, 7), np.zeros(7)])
    assert generation_error(demo, gen) == pytest.approx(0.0, abs=1e-12)


def test_generation_error_refuses_mismatched_dimensions():
    with pytest.raises(ValueError, match="argument 'generated'"):
        generation_error(np.zeros((5, 2)), np.zeros((5, 3)))
    with pytest.raises(ValueError, match="n_frames"):
        resample(np.zeros((5, 2)), 0)


# --------------------------------------------------------------------------- orientation (SPEC §9)


def _about(axis, degrees):
    """Unit quaternions (w, x, y, z) of turns by ``degrees`` about ``axis``."""
    half = np.radians(np.asarray(degrees, dtype=float)) / 2.0
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    return np.concatenate([np.cos(half)[..., None], np.sin(half)[..., None] * axis], axis=-1)


IDENTITY = np.array([[1.0, 0.0, 0.0, 0.0]])


def test_orientation_error_is_the_geodesic_angle_in_degrees():
    from rpdhmm.evaluation import orientation_error

    # a quarter turn about z: q = (cos 45°, 0, 0, sin 45°), 2 acos(cos 45°) = 90°
    quarter = np.array([[np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)]])
    assert orientation_error(IDENTITY, quarter) == pytest.approx(90.0, abs=1e-12)
    assert orientation_error(quarter, IDENTITY) == pytest.approx(90.0, abs=1e-12)
    # q and -q are the same rotation
    q = _about([1.0, 2.0, 3.0], [10.0, 50.0, 170.0])
    assert orientation_error(q, -q) == 0.0
    assert orientation_error(q, q) == 0.0
    # a half turn about x, either sign: 180°
    assert orientation_error(IDENTITY, [[0.0, 1.0, 0.0, 0.0]]) == pytest.approx(180.0)
    assert orientation_error(IDENTITY, [[0.0, -1.0, 0.0, 0.0]]) == pytest.approx(180.0)
    # the mean over frames: 0°, 30° and 120° about three axes -> 50°
    gen = np.array([IDENTITY[0], _about([0, 1, 0], 30.0), _about([1, 1, 0], 120.0)])
    assert orientation_error(np.repeat(IDENTITY, 3, axis=0), gen) == pytest.approx(50.0)
    # the formula itself, 2 acos |<q, q^>|, on random pairs (away from 0°, where
    # acos loses digits)
    rng = np.random.default_rng(3)
    a = rng.normal(size=(40, 4))
    b = rng.normal(size=(40, 4))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    want = np.mean(np.degrees(2.0 * np.arccos(np.abs(np.sum(a * b, axis=1)))))
    assert orientation_error(a, b) == pytest.approx(want, rel=1e-12)


def test_orientation_error_resamples_the_generated_as_D_does():
    from rpdhmm.evaluation import orientation_error, resample_orientations

    # a steady 90° turn about z in 50 frames; generated in 7 frames: slerp on
    # normalised time t / (T - 1) gives it back exactly
    demo = _about([0, 0, 1], np.linspace(0.0, 90.0, 50))
    gen = _about([0, 0, 1], np.linspace(0.0, 90.0, 7))
    assert orientation_error(demo, gen) == pytest.approx(0.0, abs=1e-9)
    # a constant offset of 20° about x survives the resampling
    tilt = _about([1, 0, 0], 20.0)
    from rpdhmm.orientation import multiply

    assert orientation_error(demo, multiply(gen, tilt)) == pytest.approx(20.0, abs=1e-9)
    # the generated sequence's own sign flips do not matter
    flipped = gen.copy()
    flipped[::2] *= -1.0
    assert orientation_error(demo, flipped) == pytest.approx(0.0, abs=1e-9)
    # resampling: unit norm, the ends kept, the midpoint halfway along the arc
    out = resample_orientations(gen, 11)
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(out[[0, -1]], gen[[0, -1]], atol=1e-15)
    np.testing.assert_allclose(out[5], _about([0, 0, 1], 45.0), atol=1e-15)
    # one generated frame is held for every demonstrated frame
    assert orientation_error(demo[:3], gen[:1]) == pytest.approx(
        np.linspace(0.0, 90.0, 50)[:3].mean(), abs=1e-9)


def test_orientation_error_refuses_what_is_no_orientation_sequence():
    from rpdhmm.evaluation import orientation_error, resample_orientations

    q = _about([0, 0, 1], np.linspace(0.0, 90.0, 5))
    P = r"^rpdhmm\.orientation_error: argument "
    with pytest.raises(ValueError, match=P + r"'generated': expected \(T, 4\) unit quaternions "
                       r"\(w, x, y, z\), scalar first, got shape \(5, 3\)"):
        orientation_error(q, q[:, :3])
    with pytest.raises(ValueError, match=P + r"'demonstrated': expected a 2-D array, got "
                       r"shape \(4,\)"):
        orientation_error(q[0], q)
    with pytest.raises(ValueError, match=P + r"'demonstrated': expected at least 1 frame, got "
                       r"0 \(shape \(0, 4\)\)"):
        orientation_error(q[:0], q)
    with pytest.raises(ValueError, match=P + r"'generated': expected unit quaternions \(\|q\| "
                       r"within 1e-06 of 1\), got \|q\| = 2 at index \(3,\)"):
        orientation_error(q, np.vstack([q[:3], 2 * q[3:4], q[4:]]))
    with pytest.raises(ValueError, match=P + r"'generated': expected finite values, got nan"):
        orientation_error(q, np.where(np.arange(20).reshape(5, 4) == 9, np.nan, q))
    with pytest.raises(TypeError, match=P + r"'generated': expected an array of real numbers"):
        orientation_error(q, "1, 0, 0, 0")
    with pytest.raises(ValueError, match=r"^rpdhmm\.resample_orientations: argument 'n_frames': "
                       r"expected an integer >= 1, got 0"):
        resample_orientations(q, 0)
    with pytest.raises(ValueError, match=r"^rpdhmm\.resample_orientations: argument 'n_frames': "
                       r"expected at most \d+ frames for m = 4"):
        resample_orientations(q, 10**12)


def test_the_experiments_use_the_library_orientation_error():
    from rpdhmm import evaluation
    from rpdhmm.experiments import robottasks

    assert robottasks.orientation_error is evaluation.orientation_error
    assert robottasks.resample_orientations is evaluation.resample_orientations
