"""Given-frame peers: the methods a user would pick instead of rpdhmm.

Each peer is told which object a demonstration refers to (the *true*
reference); rpdhmm has to find it.  They serve as baselines in the
leave-one-out evaluation of :mod:`rpdhmm.experiments.harness`.

* :class:`TPGMM` -- task-parameterised Gaussian mixture model with Gaussian
  mixture regression (Calinon, "A tutorial on task-parameterized movement
  learning and retrieval", Intelligent Service Robotics 9, 2016), in NumPy.
  No maintained package implements it, so it lives here.
* :class:`TPGMMMethod`, :class:`DMPMethod`, :class:`MeanMethod` -- the peers
  behind one interface (:class:`GivenFrameMethod`): ``fit(demos,
  references)`` then ``generate(scene, trajector, reference, n_frames)``.
  All three work for m = 2 and m = 3.
* :class:`CartesianDMPMethod` -- ``movement_primitives.dmp.CartesianDMP``
  (position and orientation, m = 3) in the reference frame; besides
  ``generate`` it has ``generate_pose`` for a pose path.

Frames given to the peers
-------------------------
Only object *positions* are known in an rpdhmm scene, so every peer builds
its frames from positions, the same information rpdhmm gets:

* the **start frame**: origin at the trajector's first position, camera axes;
* the **reference frame**: origin at the reference, axes of
  ``reference_type`` (default ``"C2"``: x axis from the reference toward the
  trajector's start, :func:`rpdhmm.frames.make_frame`).  When the reference
  is the trajector's own start (``"x0"``, the C3 verbs) the C2 axes are
  undefined and the camera axes are used, i.e. the C3 frame.

Orientations that come with some external data sets (a drawn target
orientation) are not given to the peers; they are not part of a scene.

TP-GMM (Calinon 2016, Sec. 3)
-----------------------------
Each demonstration ``n`` of ``T_n`` frames gets the phase ``t = 0 .. 1``
(``linspace``, so demonstrations of different lengths are aligned on
normalised time) and is observed in each of its ``P`` frames
``(A_j, b_j)`` as ``X^(j) = [t, A_j^-1 (x - b_j)]`` (eq. 4 of the tutorial with
the time row of ``A`` equal to 1 and of ``b`` equal to 0).  A component
``i`` has a prior ``π_i`` and, per frame, a full Gaussian
``(μ_i^(j), Σ_i^(j))`` over ``[t, x']``; EM maximises
``Σ_t log Σ_i π_i Π_j N(X_t^(j) | μ_i^(j), Σ_i^(j))`` (eq. 6-8).

* Initialisation: time-based segmentation, ``K`` equal phase intervals.
* Regularisation: after every M-step ``Σ_i^(j) += diag(reg · var^(j))``, with
  ``var^(j)`` the per-dimension variance of all data in frame ``j``
  (default ``reg = 1e-3``: a floor of about 3 % of the data's standard
  deviation per dimension, scale-free, so pixels and metres behave alike).
  A component that loses all its data keeps its previous parameters.
* Reproduction for new frames: every frame's Gaussians are moved to the world
  (``A_j μ + b_j``, ``A_j Σ A_jᵀ``) and multiplied per component
  (:func:`product_of_gaussians`, eq. 9); Gaussian mixture regression on
  ``t`` (:func:`gmr`, eq. 12-14) gives the trajectory and its covariance.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from .._validation import _describe, as_array, as_trajectory, check_positive_int, fail
from ..data import Demonstration, Scene
from ..evaluation import resample
from ..frames import (
    CENTER,
    RESERVED_REFERENCES,
    X0,
    Frame,
    make_frame,
    reference_heading,
    to_intrinsic,
    to_world,
)

__all__ = [
    "REFERENCE_TYPES",
    "TPGMM",
    "CartesianDMPMethod",
    "DMPMethod",
    "GivenFrameMethod",
    "MeanMethod",
    "MissingDependencyError",
    "Pose",
    "TPGMMMethod",
    "gmr",
    "peer_frames",
    "product_of_gaussians",
    "reference_position",
    "time_normalised_mean",
]

#: Axes of the reference frame a peer may use (see the module docstring).
REFERENCE_TYPES = ("C2", "C1")

_LOG_2PI = float(np.log(2.0 * np.pi))


class MissingDependencyError(ImportError):
    """An optional package a peer needs is not installed."""


# --------------------------------------------------------------------------- Gaussians


def product_of_gaussians(means: Any, covariances: Any) -> tuple[np.ndarray, np.ndarray]:
    """The product of P Gaussians ``N(μ_j, Σ_j)`` as one Gaussian (Calinon 2016, eq. 9).

    ``means`` (P, D), ``covariances`` (P, D, D) symmetric positive definite.
    Returns ``(μ, Σ)`` with ``Σ = (Σ_j Σ_j^-1)^-1`` and
    ``μ = Σ Σ_j Σ_j^-1 μ_j``; leading batch axes are allowed
    (``(..., P, D)`` and ``(..., P, D, D)``).
    """
    mu = as_array(means, "product_of_gaussians", "means")
    cov = as_array(covariances, "product_of_gaussians", "covariances")
    if mu.ndim < 2 or mu.shape[-2] < 1:
        fail("product_of_gaussians", "means", "a (P, D) array with P >= 1", f"shape {mu.shape}")
    if cov.shape != mu.shape + mu.shape[-1:]:
        fail(
            "product_of_gaussians",
            "covariances",
            f"shape {mu.shape + mu.shape[-1:]} (one D x D matrix per mean)",
            f"shape {cov.shape}",
        )
    try:
        prec = np.linalg.inv(cov)
        prec_sum = prec.sum(axis=-3)
        cov_out = np.linalg.inv(prec_sum)
    except np.linalg.LinAlgError:
        fail("product_of_gaussians", "covariances", "invertible matrices", "a singular one")
    info = np.einsum("...pij,...pj->...i", prec, mu)
    mean_out = np.einsum("...ij,...j->...i", cov_out, info)
    cov_out = 0.5 * (cov_out + np.swapaxes(cov_out, -1, -2))
    return mean_out, cov_out


def gmr(
    priors: Any,
    means: Any,
    covariances: Any,
    inputs: Any,
    in_dims: Sequence[int] = (0,),
) -> tuple[np.ndarray, np.ndarray]:
    """Gaussian mixture regression (Calinon 2016, eq. 12-14).

    ``priors`` (K,), ``means`` (K, D), ``covariances`` (K, D, D) a GMM over
    ``[input, output]``; ``inputs`` (n,) or (n, len(in_dims)) the query
    points; ``in_dims`` the input dimensions (default: the first), the others
    are the output.  Returns the conditional means (n, D_out) and the
    covariances (n, D_out, D_out) of the mixture's conditional, moment-matched.
    """
    fn = "gmr"
    pi = as_array(priors, fn, "priors", ndim=1)
    mu = as_array(means, fn, "means", ndim=2)
    cov = as_array(covariances, fn, "covariances", ndim=3)
    K, D = mu.shape
    if pi.shape[0] != K or K < 1:
        fail(fn, "priors", f"{K} priors (one per row of 'means')", f"shape {pi.shape}")
    if np.any(pi < 0) or not pi.sum() > 0:
        fail(fn, "priors", "non-negative priors with a positive sum", str(pi))
    if cov.shape != (K, D, D):
        fail(fn, "covariances", f"shape {(K, D, D)}", f"shape {cov.shape}")
    ins = [int(i) for i in in_dims]
    if not ins or len(set(ins)) != len(ins) or any(i < 0 or i >= D for i in ins) or len(ins) >= D:
        fail(
            fn,
            "in_dims",
            f"distinct input dimensions in 0..{D - 1}, fewer than D = {D}",
            str(in_dims),
        )
    outs = [i for i in range(D) if i not in ins]
    x = as_array(inputs, fn, "inputs", ndim=(1, 2))
    if x.ndim == 1:
        x = x[:, None]
    if x.shape[1] != len(ins):
        fail(fn, "inputs", f"(n, {len(ins)}) query points", f"shape {x.shape}")
    s_ii = cov[np.ix_(range(K), ins, ins)]
    s_oi = cov[np.ix_(range(K), outs, ins)]
    s_oo = cov[np.ix_(range(K), outs, outs)]
    try:
        chol = np.linalg.cholesky(s_ii)
    except np.linalg.LinAlgError:
        fail(fn, "covariances", "positive definite input blocks", "a block that is not")
    diff = x[None, :, :] - mu[:, None, ins]  # (K, n, Di)
    z = np.linalg.solve(chol[:, None], diff[..., None])[..., 0]
    logdet = 2.0 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)
    with np.errstate(divide="ignore"):
        logp = np.log(pi)[:, None] - 0.5 * (
            np.sum(z * z, axis=2) + logdet[:, None] + len(ins) * _LOG_2PI
        )
    logp -= logp.max(axis=0, keepdims=True)
    h = np.exp(logp)
    h /= h.sum(axis=0, keepdims=True)  # (K, n)
    gain = np.linalg.solve(s_ii, np.swapaxes(s_oi, 1, 2))  # (K, Di, Do) = S_ii^-1 S_io
    gain = np.swapaxes(gain, 1, 2)  # (K, Do, Di)
    cond_mu = mu[:, None, outs] + np.einsum("koi,kni->kno", gain, diff)
    cond_cov = s_oo - np.einsum("koi,kpi->kop", gain, s_oi)
    out_mu = np.einsum("kn,kno->no", h, cond_mu)
    second = np.einsum("kn,kop->nop", h, cond_cov) + np.einsum(
        "kn,kno,knp->nop", h, cond_mu, cond_mu
    )
    out_cov = second - np.einsum("no,np->nop", out_mu, out_mu)
    return out_mu, 0.5 * (out_cov + np.swapaxes(out_cov, 1, 2))


# --------------------------------------------------------------------------- TP-GMM


def _check_frame_pair(
    value: Any, m: int | None, fn: str, argument: str
) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(value, Frame):
        A, b = np.asarray(value.R, dtype=float), np.asarray(value.origin, dtype=float)
    else:
        try:
            A_raw, b_raw = value
        except (TypeError, ValueError):
            fail(fn, argument, "a frame (A (m, m), b (m,)) or an rpdhmm Frame", _describe(value))
        A = as_array(A_raw, fn, f"{argument}.A", ndim=2)
        b = as_array(b_raw, fn, f"{argument}.b", ndim=1)
    mm = b.shape[0] if m is None else m
    if b.shape != (mm,) or A.shape != (mm, mm):
        fail(
            fn,
            argument,
            f"A of shape ({mm}, {mm}) and b of shape ({mm},)",
            f"A {A.shape}, b {b.shape}",
        )
    cond = np.linalg.cond(A)
    if not np.isfinite(cond) or cond > 1e12:
        fail(fn, f"{argument}.A", "an invertible matrix", "a singular one")
    return A, b


def _check_frame_lists(frames: Any, n: int | None, P: int | None, m: int, fn: str):
    if isinstance(frames, (str, bytes)) or not isinstance(frames, Sequence):
        fail(
            fn,
            "frames",
            "a sequence (one per demonstration) of sequences of frames (A, b)",
            _describe(frames),
            TypeError,
        )
    if n is not None and len(frames) != n:
        fail(fn, "frames", f"{n} frame lists (one per trajectory)", f"{len(frames)}")
    out = []
    for k, fl in enumerate(frames):
        if isinstance(fl, (str, bytes)) or not isinstance(fl, Sequence) or len(fl) < 1:
            fail(fn, f"frames[{k}]", "a non-empty sequence of frames (A, b)", _describe(fl))
        if P is not None and len(fl) != P:
            fail(fn, f"frames[{k}]", f"{P} frames like frames[0]", f"{len(fl)}")
        P = len(fl)
        out.append([_check_frame_pair(f, m, fn, f"frames[{k}][{j}]") for j, f in enumerate(fl)])
    return out


def _log_gauss_batch(data: np.ndarray, means: np.ndarray, covs: np.ndarray) -> np.ndarray:
    """log N(data[j] | means[j, i], covs[j, i]) as (P, K, n) for data (P, n, D)."""
    chol = np.linalg.cholesky(covs)  # (P, K, D, D)
    inv_chol = np.linalg.inv(chol)
    z = inv_chol @ np.swapaxes(data, -1, -2)[:, None] - (
        inv_chol @ means[..., None]
    )  # (P, K, D, n)
    logdet = np.log(np.diagonal(chol, axis1=-2, axis2=-1)).sum(axis=-1)  # (P, K)
    D = data.shape[-1]
    return -0.5 * (np.sum(z * z, axis=-2) + D * _LOG_2PI) - logdet[..., None]


class TPGMM:
    """Task-parameterised GMM with GMR on time (Calinon 2016).

    Parameters
    ----------
    n_components:
        K, the number of Gaussians (default 8).
    reg:
        Relative covariance floor: ``diag(reg · var)`` is added to every
        covariance after each M-step, ``var`` being the per-dimension
        variance of the data in that frame (default 1e-3).
    max_iter, tol:
        EM stops after ``max_iter`` iterations (default 100) or when the
        average log-likelihood per data point improves by less than ``tol``
        nats (default 1e-4).

    Attributes after :meth:`fit`: ``priors_`` (K,), ``means_`` (P, K, 1+m),
    ``covariances_`` (P, K, 1+m, 1+m) in the frames (dimension 0 is the phase
    t in [0, 1]), ``log_likelihood_`` (per data point), ``n_iter_``,
    ``converged_``.
    """

    def __init__(
        self, n_components: int = 8, *, reg: float = 1e-3, max_iter: int = 100, tol: float = 1e-4
    ) -> None:
        self.n_components = check_positive_int(n_components, "TPGMM", "n_components")
        self.reg = _positive_float(reg, "TPGMM", "reg")
        self.max_iter = check_positive_int(max_iter, "TPGMM", "max_iter")
        self.tol = _positive_float(tol, "TPGMM", "tol")

    # -- fitting

    def fit(self, trajectories: Sequence[Any], frames: Sequence[Sequence[Any]]) -> TPGMM:
        """Fit on world trajectories (each (T_n, m), T_n >= 2) and their frames
        (``frames[n]`` the P frames ``(A, b)`` of trajectory n, same P for all).
        Returns self."""
        fn = "TPGMM.fit"
        if (
            isinstance(trajectories, (str, bytes, np.ndarray))
            or not isinstance(trajectories, Sequence)
            or len(trajectories) < 1
        ):
            fail(
                fn, "trajectories", "a non-empty sequence of (T, m) arrays", _describe(trajectories)
            )
        trajs = []
        for k, x in enumerate(trajectories):
            m = trajs[0].shape[1] if trajs else None
            trajs.append(as_trajectory(x, fn, f"trajectories[{k}]", m=m, min_frames=2))
        m = trajs[0].shape[1]
        fl = _check_frame_lists(frames, len(trajs), None, m, fn)
        P = len(fl[0])
        K = self.n_components
        n_points = sum(x.shape[0] for x in trajs)
        if n_points < K:
            fail(fn, "trajectories", f"at least n_components = {K} points in all", str(n_points))
        data = np.empty((P, n_points, 1 + m))
        row = 0
        for x, frs in zip(trajs, fl):
            T = x.shape[0]
            for j, (A, b) in enumerate(frs):
                data[j, row : row + T, 0] = np.linspace(0.0, 1.0, T)
                data[j, row : row + T, 1:] = np.linalg.solve(A, (x - b).T).T
            row += T
        self._fit_data(data)
        self.dim_ = m
        self.n_frames_ = P
        return self

    def _fit_data(self, data: np.ndarray) -> None:
        P, n, D = data.shape
        K = self.n_components
        floor = np.zeros((P, D, D))
        for j in range(P):
            var = data[j].var(axis=0)
            var = np.where(var > 0, var, 1.0)
            floor[j] = np.diag(self.reg * var)
        # time-based segmentation: K equal phase intervals
        edges = np.linspace(0.0, 1.0, K + 1)
        t = data[0, :, 0]
        label = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, K - 1)
        priors = np.empty(K)
        means = np.empty((P, K, D))
        covs = np.empty((P, K, D, D))
        order = np.argsort(t, kind="stable")
        for i in range(K):
            idx = np.flatnonzero(label == i)
            if idx.size < 2:  # few points: take the nearest in time
                idx = order[int(i * n / K) : max(int((i + 1) * n / K), int(i * n / K) + 2)]
            priors[i] = idx.size
            for j in range(P):
                seg = data[j, idx]
                means[j, i] = seg.mean(axis=0)
                covs[j, i] = np.cov(seg.T, bias=True) + floor[j]
        priors /= priors.sum()
        prev = -np.inf
        converged = False
        n_iter = 0
        while n_iter < self.max_iter:
            n_iter += 1
            logp = np.log(priors)[:, None] + _log_gauss_batch(data, means, covs).sum(axis=0)
            top = logp.max(axis=0)
            lse = top + np.log(np.exp(logp - top).sum(axis=0))
            ll = float(lse.mean())
            h = np.exp(logp - lse)
            if ll - prev < self.tol:
                converged = True
                break
            prev = ll
            nk = h.sum(axis=1)
            alive = nk >= 1e-8 * n  # an emptied component keeps its parameters
            w = h[alive] / nk[alive, None]  # (K', n)
            mu = np.einsum("kn,pnd->pkd", w, data)
            dev = data[:, None, :, :] - mu[:, :, None, :]  # (P, K', n, D)
            means[:, alive] = mu
            covs[:, alive] = np.swapaxes(dev * w[None, :, :, None], -1, -2) @ dev + floor[:, None]
            priors = np.maximum(nk, 1e-300) / nk.sum()
        self.priors_ = priors
        self.means_ = means
        self.covariances_ = 0.5 * (covs + np.swapaxes(covs, -1, -2))
        self.log_likelihood_ = ll
        self.n_iter_ = n_iter
        self.converged_ = converged

    # -- reproduction

    def _check_fitted(self, fn: str) -> None:
        if not hasattr(self, "priors_"):
            fail(fn, "self", "a fitted TPGMM (call fit first)", "an unfitted one")

    def world_gaussians(self, frames: Sequence[Any]) -> tuple[np.ndarray, np.ndarray]:
        """The components for new frames (P frames ``(A, b)``): each frame's
        Gaussians moved to the world and multiplied per component.  Returns
        means (K, 1+m) and covariances (K, 1+m, 1+m); dimension 0 is t."""
        fn = "TPGMM.world_gaussians"
        self._check_fitted(fn)
        fl = _check_frame_lists([frames], 1, self.n_frames_, self.dim_, fn)[0]
        D = 1 + self.dim_
        K = self.n_components
        mus = np.empty((K, self.n_frames_, D))
        covs = np.empty((K, self.n_frames_, D, D))
        for j, (A, b) in enumerate(fl):
            At = np.eye(D)
            At[1:, 1:] = A
            bt = np.concatenate([[0.0], b])
            mus[:, j] = self.means_[j] @ At.T + bt
            covs[:, j] = At @ self.covariances_[j] @ At.T
        return product_of_gaussians(mus, covs)

    def predict(self, frames: Sequence[Any], n_frames: int, *, return_covariance: bool = False):
        """The trajectory of ``n_frames`` positions (phase 0 .. 1) for new
        frames (the P frames ``(A, b)`` of the new situation), by GMR on t.
        With ``return_covariance`` also the (n_frames, m, m) covariances."""
        n = check_positive_int(n_frames, "TPGMM.predict", "n_frames", 2)
        mu, cov = self.world_gaussians(frames)
        out, out_cov = gmr(self.priors_, mu, cov, np.linspace(0.0, 1.0, n))
        return (out, out_cov) if return_covariance else out


def _positive_float(value: Any, fn: str, argument: str) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)):
        fail(fn, argument, "a positive real number", _describe(value), TypeError)
    v = float(value)
    if not np.isfinite(v) or v <= 0:
        fail(fn, argument, "a finite number > 0", repr(value))
    return v


# --------------------------------------------------------------------------- frames from scenes


def reference_position(
    scene: Scene, trajector: str, reference: str, fn: str = "reference_position"
) -> np.ndarray:
    """Position of a reference-point candidate (eq. 7) in ``scene``: an object
    id other than the trajector, ``"x0"`` (the trajector) or ``"center"``."""
    if not isinstance(scene, Scene):
        fail(fn, "scene", "a Scene", _describe(scene), TypeError)
    if not isinstance(trajector, str) or trajector not in scene.objects:
        fail(fn, "trajector", f"one of the scene's objects {list(scene.objects)}", repr(trajector))
    if reference == X0:
        return np.asarray(scene[trajector])
    if reference == CENTER:
        return np.asarray(scene.center)
    if not isinstance(reference, str) or reference not in scene.objects or reference == trajector:
        allowed = [k for k in scene.objects if k != trajector] + list(RESERVED_REFERENCES)
        fail(fn, "reference", f"one of {allowed}", repr(reference))
    return np.asarray(scene[reference])


def peer_frames(x_first: Any, x_ref: Any, reference_type: str = "C2",
                heading: float | None = None) -> tuple[Frame, Frame]:
    """The peers' (start frame, reference frame) for a trajector starting at
    ``x_first`` and a reference at ``x_ref`` (module docstring).  A reference
    with a ``heading`` (radians, the scene's orientation of it) gives the
    frame it carries: C1 turned with the heading, whatever ``reference_type``.
    The reference frame falls back to C3 (camera axes at ``x_first``) when the
    reference coincides with the start."""
    if reference_type not in REFERENCE_TYPES:
        fail("peer_frames", "reference_type", f"one of {REFERENCE_TYPES}", repr(reference_type))
    start = make_frame("C3", x_first)
    ref = (make_frame(reference_type, x_first, x_ref) if heading is None
           else make_frame("C1", x_first, x_ref, heading=heading))
    if not ref.valid or np.allclose(np.asarray(x_ref), np.asarray(x_first), rtol=0, atol=1e-9):
        ref = start
    return start, ref


def time_normalised_mean(
    trajectories: Sequence[np.ndarray], n_samples: int | None = None
) -> np.ndarray:
    """The mean of trajectories resampled to a common length on normalised
    time (default: the rounded mean length)."""
    if not trajectories:
        fail("time_normalised_mean", "trajectories", "at least one trajectory", "none")
    n = (
        n_samples
        if n_samples is not None
        else round(float(np.mean([len(x) for x in trajectories])))
    )
    n = max(int(n), 2)
    return np.mean([resample(x, n) for x in trajectories], axis=0)


# --------------------------------------------------------------------------- the common interface


class Pose:
    """A generated pose path: ``trajectory`` (T, m) positions and
    ``orientation`` (T, 4) unit quaternions, or ``None`` (positions only)."""

    def __init__(self, trajectory: Any, orientation: Any = None) -> None:
        self.trajectory = np.asarray(trajectory, dtype=float)
        self.orientation = None if orientation is None else np.asarray(orientation, dtype=float)


@runtime_checkable
class GivenFrameMethod(Protocol):
    """What the leave-one-out harness needs from a method.

    ``fit(demos, references)``: learn one motion from demonstrations of one
    verb; ``references[l]`` names demonstration l's reference (a candidate of
    eq. 7).  Given-frame peers require it; a method that estimates the
    references (rpdhmm) accepts ``None`` and then reports its choice through
    ``chosen_references()``.  ``fit`` replaces anything learnt before.

    ``generate(scene, trajector, reference, n_frames)``: the (n_frames, m)
    world trajectory for the trajector of ``scene`` relative to
    ``reference``.
    """

    name: str
    estimates_references: bool

    def fit(self, demos: Sequence[Demonstration], references: Sequence[str] | None) -> Any: ...

    def generate(
        self, scene: Scene, trajector: str, reference: str | None, n_frames: int
    ) -> np.ndarray: ...


class _GivenFrame:
    """Shared checks and frame handling of the given-frame peers."""

    name = "given-frame"
    estimates_references = False

    def __init__(self, reference_type: str = "C2") -> None:
        if reference_type not in REFERENCE_TYPES:
            fail(
                type(self).__name__,
                "reference_type",
                f"one of {REFERENCE_TYPES}",
                repr(reference_type),
            )
        self.reference_type = reference_type

    def _fn(self, what: str) -> str:
        return f"{type(self).__name__}.{what}"

    def _check_fit(
        self, demos: Any, references: Any
    ) -> tuple[list[Demonstration], list[np.ndarray]]:
        fn = self._fn("fit")
        if (
            isinstance(demos, (str, bytes, Demonstration))
            or not isinstance(demos, Sequence)
            or not demos
        ):
            fail(fn, "demos", "a non-empty sequence of Demonstration", _describe(demos))
        for k, d in enumerate(demos):
            if not isinstance(d, Demonstration):
                fail(fn, f"demos[{k}]", "a Demonstration", _describe(d), TypeError)
            if d.T < 2:
                fail(fn, f"demos[{k}]", "a trajectory of at least 2 frames", f"T = {d.T}")
            if d.m != demos[0].m:
                fail(fn, f"demos[{k}]", f"m = {demos[0].m} like demos[0]", f"m = {d.m}")
            if d.verb != demos[0].verb:
                fail(
                    fn,
                    f"demos[{k}]",
                    f"the verb {demos[0].verb!r} of demos[0] (one motion per model)",
                    repr(d.verb),
                )
        if references is None:
            fail(
                fn,
                "references",
                "the true reference of every demonstration (a given-frame peer "
                "does not estimate them)",
                "None",
            )
        if (
            isinstance(references, (str, bytes))
            or not isinstance(references, Sequence)
            or len(references) != len(demos)
        ):
            fail(
                fn,
                "references",
                f"{len(demos)} reference names (one per demonstration)",
                _describe(references),
            )
        points = []
        for k, (d, r) in enumerate(zip(demos, references)):
            cands = d.reference_candidates()
            if not isinstance(r, str) or r not in cands:
                fail(
                    fn,
                    f"references[{k}]",
                    f"one of demonstration {d.id!r}'s candidates {list(cands)}",
                    repr(r),
                )
            points.append(np.asarray(cands[r]))
        #: the heading of every training demonstration's reference (None
        #: where its scene gives it no orientation), for :func:`peer_frames`
        self.headings_ = [reference_heading(d.scene, r) for d, r in zip(demos, references)]
        return list(demos), points

    def _scene_frames(self, scene: Any, trajector: Any, reference: Any, n_frames: Any):
        fn = self._fn("generate")
        if not hasattr(self, "dim_"):
            fail(fn, "self", f"a fitted {type(self).__name__} (call fit first)", "an unfitted one")
        if reference is None:
            fail(
                fn,
                "reference",
                "the true reference (a given-frame peer does not estimate it)",
                "None",
            )
        n = check_positive_int(n_frames, fn, "n_frames", 2)
        x_ref = reference_position(scene, trajector, reference, fn)
        if scene.m != self.dim_:
            fail(fn, "scene", f"an m = {self.dim_} scene like the training data", f"m = {scene.m}")
        x_first = np.asarray(scene[trajector])
        heading = reference_heading(scene, reference)
        return x_first, peer_frames(x_first, x_ref, self.reference_type, heading), n

    def _local_trajectories(self, demos, points, which: int) -> list[np.ndarray]:
        out = []
        for d, p, h in zip(demos, points, self.headings_):
            frame = peer_frames(d.x0, p, self.reference_type, h)[which]
            out.append(to_intrinsic(d.trajectory, frame))
        return out


class TPGMMMethod(_GivenFrame):
    """TP-GMM + GMR with a start frame and a reference frame (module docstring).

    ``n_components`` K (default 8) and the :class:`TPGMM` options ``reg``,
    ``max_iter``, ``tol``; ``reference_type`` the reference frame's axes.
    """

    name = "TP-GMM"

    def __init__(
        self,
        n_components: int = 8,
        *,
        reference_type: str = "C2",
        reg: float = 1e-3,
        max_iter: int = 100,
        tol: float = 1e-4,
    ) -> None:
        super().__init__(reference_type)
        self.model = TPGMM(n_components, reg=reg, max_iter=max_iter, tol=tol)

    def fit(self, demos: Sequence[Demonstration], references: Sequence[str] | None) -> TPGMMMethod:
        demos, points = self._check_fit(demos, references)
        frames = [
            [(f.R, f.origin) for f in peer_frames(d.x0, p, self.reference_type, h)]
            for d, p, h in zip(demos, points, self.headings_)
        ]
        self.model.fit([d.trajectory for d in demos], frames)
        self.dim_ = demos[0].m
        return self

    def generate(
        self, scene: Scene, trajector: str, reference: str | None, n_frames: int
    ) -> np.ndarray:
        _, frames, n = self._scene_frames(scene, trajector, reference, n_frames)
        return self.model.predict([(f.R, f.origin) for f in frames], n)


class MeanMethod(_GivenFrame):
    """The time-normalised mean of the training demonstrations in the
    reference frame, moved to the new scene's reference frame."""

    name = "mean"

    def fit(self, demos: Sequence[Demonstration], references: Sequence[str] | None) -> MeanMethod:
        demos, points = self._check_fit(demos, references)
        self.mean_ = time_normalised_mean(self._local_trajectories(demos, points, 1))
        self.dim_ = demos[0].m
        return self

    def generate(
        self, scene: Scene, trajector: str, reference: str | None, n_frames: int
    ) -> np.ndarray:
        _, (_, ref), n = self._scene_frames(scene, trajector, reference, n_frames)
        return to_world(resample(self.mean_, n), ref)


def _import_dmp(name: str = "DMP", method: str = "DMPMethod"):
    """``movement_primitives.dmp.<name>``, or :class:`MissingDependencyError`
    naming the peer ``method`` that needs it."""
    try:
        dmp = importlib.import_module("movement_primitives.dmp")
    except ImportError as err:
        raise MissingDependencyError(
            f"{method} needs movement_primitives and pytransform3d: "
            f"pip install movement_primitives pytransform3d ({err})"
        ) from err
    return getattr(dmp, name)


class DMPMethod(_GivenFrame):
    """A DMP (``movement_primitives.dmp.DMP``) learned on the time-normalised
    mean of the demonstrations in the reference frame.

    For a new scene the DMP starts at the trajector's position and ends at the
    training demonstrations' mean goal, both in the new reference frame, and
    is moved back to the world.  ``n_weights`` per dimension (default 50);
    the DMP runs over execution time 1 with one step per sample of the mean.
    Needs ``pip install movement_primitives pytransform3d``
    (:class:`MissingDependencyError` otherwise).
    """

    name = "DMP"

    def __init__(self, n_weights: int = 50, *, reference_type: str = "C2") -> None:
        super().__init__(reference_type)
        self.n_weights = check_positive_int(n_weights, "DMPMethod", "n_weights")
        _import_dmp()

    def fit(self, demos: Sequence[Demonstration], references: Sequence[str] | None) -> DMPMethod:
        DMP = _import_dmp()
        demos, points = self._check_fit(demos, references)
        mean = time_normalised_mean(self._local_trajectories(demos, points, 1))
        n = mean.shape[0]
        t = np.linspace(0.0, 1.0, n)
        dmp = DMP(
            n_dims=mean.shape[1],
            execution_time=1.0,
            dt=1.0 / (n - 1),
            n_weights_per_dim=self.n_weights,
        )
        dmp.imitate(t, mean)
        self.dmp_ = dmp
        self.goal_ = mean[-1].copy()
        self.n_samples_ = n
        self.dim_ = demos[0].m
        return self

    def generate(
        self, scene: Scene, trajector: str, reference: str | None, n_frames: int
    ) -> np.ndarray:
        x_first, (_, ref), n = self._scene_frames(scene, trajector, reference, n_frames)
        start = to_intrinsic(x_first, ref)
        self.dmp_.configure(start_y=start, goal_y=self.goal_)
        t, y = self.dmp_.open_loop()
        y = np.asarray(y)[np.asarray(t) <= 1.0 + 0.5 / (self.n_samples_ - 1)]
        return to_world(resample(y, n), ref)


def _continuous(q: np.ndarray) -> np.ndarray:
    """Quaternions (T, 4) with signs flipped so that neighbours have a
    non-negative dot product (the double cover made continuous in time)."""
    out = np.array(q, dtype=float)
    for t in range(1, len(out)):
        if float(np.dot(out[t], out[t - 1])) < 0.0:
            out[t] = -out[t]
    return out


class CartesianDMPMethod(_GivenFrame):
    """A Cartesian DMP (``movement_primitives.dmp.CartesianDMP``: position
    and unit quaternion) learned on the time-normalised mean pose of the
    demonstrations in the reference frame (m = 3 only).

    Positions as :class:`DMPMethod`; orientations are taken relative to the
    reference frame (:func:`rpdhmm.orientation.orientation_to_frame`),
    averaged per normalised time step (Karcher mean) and made continuous in
    sign.  For a new scene the DMP starts at the trajector's position and the
    given start orientation and ends at the training demonstrations' mean goal
    pose, all in the new reference frame, and is moved back to the world.

    The orientations come from ``Demonstration.orientation`` when every
    demonstration has one, else from :meth:`fit_orientations` (one (T, 4)
    array per demonstration, called after :meth:`fit`).  ``n_weights`` per
    dimension (default 50).  Needs ``pip install movement_primitives
    pytransform3d`` (:class:`MissingDependencyError` otherwise).
    """

    name = "CartesianDMP"

    def __init__(self, n_weights: int = 50, *, reference_type: str = "C2") -> None:
        super().__init__(reference_type)
        self.n_weights = check_positive_int(n_weights, "CartesianDMPMethod", "n_weights")
        _import_dmp("CartesianDMP", "CartesianDMPMethod")

    def fit(self, demos: Sequence[Demonstration],
            references: Sequence[str] | None) -> CartesianDMPMethod:
        demos, points = self._check_fit(demos, references)
        if demos[0].m != 3:
            fail(self._fn("fit"), "demos", "m = 3 demonstrations (a pose in 3-D)",
                 f"m = {demos[0].m}")
        self._frames = [peer_frames(d.x0, p, self.reference_type, h)[1]
                        for d, p, h in zip(demos, points, self.headings_)]
        self._lengths = [d.T for d in demos]
        self.mean_ = time_normalised_mean(self._local_trajectories(demos, points, 1))
        self.dim_ = 3
        self.__dict__.pop("dmp_", None)
        quats = [getattr(d, "orientation", None) for d in demos]
        if all(q is not None for q in quats):
            self.fit_orientations(quats)
        return self

    def fit_orientations(self, orientations: Sequence[Any]) -> CartesianDMPMethod:
        """Learn the orientation part from one (T_n, 4) quaternion array per
        training demonstration (in the order given to :meth:`fit`)."""
        from ..orientation import as_quaternions, karcher_mean, orientation_to_frame

        fn = self._fn("fit_orientations")
        if not hasattr(self, "_frames"):
            fail(fn, "self", "a fitted CartesianDMPMethod (call fit first)", "an unfitted one")
        if isinstance(orientations, (str, bytes)) or not isinstance(orientations, Sequence) \
                or len(orientations) != len(self._frames):
            fail(fn, "orientations", f"{len(self._frames)} quaternion arrays (one per "
                 "demonstration)", _describe(orientations))
        n = self.mean_.shape[0]
        local = []
        for k, (q, frame, T) in enumerate(zip(orientations, self._frames, self._lengths)):
            q = as_quaternions(q, fn, f"orientations[{k}]")
            if q.shape != (T, 4):
                fail(fn, f"orientations[{k}]", f"shape ({T}, 4) like its trajectory",
                     f"shape {q.shape}")
            rel = _continuous(orientation_to_frame(q, frame))
            idx = np.rint(np.linspace(0.0, T - 1, n)).astype(int)
            local.append(rel[idx])
        stack = np.array(local)  # (N, n, 4)
        mean_q = _continuous(np.array([karcher_mean(stack[:, t]) for t in range(n)]))
        CartesianDMP = _import_dmp("CartesianDMP", "CartesianDMPMethod")
        t = np.linspace(0.0, 1.0, n)
        dmp = CartesianDMP(execution_time=1.0, dt=1.0 / (n - 1),
                           n_weights_per_dim=self.n_weights)
        dmp.imitate(t, np.hstack([self.mean_, mean_q]))
        self.dmp_ = dmp
        self.start_orientation_ = mean_q[0].copy()
        self.goal_ = np.concatenate([self.mean_[-1], mean_q[-1]])
        self.n_samples_ = n
        return self

    def generate_pose(self, scene: Scene, trajector: str, reference: str | None, n_frames: int,
                      start_orientation: Any = None):
        """The pose path for a new scene: an object with ``trajectory``
        (n_frames, 3) and ``orientation`` (n_frames, 4).  ``start_orientation``
        is the trajector's current orientation (world); ``None`` starts from
        the training demonstrations' mean start orientation."""
        from ..orientation import as_quaternions, orientation_to_frame, orientation_to_world

        fn = self._fn("generate_pose")
        x_first, (_, ref), n = self._scene_frames(scene, trajector, reference, n_frames)
        if not hasattr(self, "dmp_"):
            fail(fn, "self", "orientations to learn from (Demonstration.orientation or "
                 "fit_orientations)", "none")
        if start_orientation is None:
            q0 = self.start_orientation_
        else:
            q0 = orientation_to_frame(as_quaternions(start_orientation, fn, "start_orientation"),
                                      ref)
            if float(np.dot(q0, self.start_orientation_)) < 0.0:
                q0 = -q0
        self.dmp_.configure(start_y=np.concatenate([to_intrinsic(x_first, ref), q0]),
                            goal_y=self.goal_)
        t, y = self.dmp_.open_loop()
        y = np.asarray(y)[np.asarray(t) <= 1.0 + 0.5 / (self.n_samples_ - 1)]
        idx = np.linspace(0.0, len(y) - 1, n)
        pos = resample(y[:, :3], n)
        quat = y[np.rint(idx).astype(int), 3:]
        quat = quat / np.linalg.norm(quat, axis=1, keepdims=True)
        return Pose(to_world(pos, ref), orientation_to_world(quat, ref))

    def generate(
        self, scene: Scene, trajector: str, reference: str | None, n_frames: int
    ) -> np.ndarray:
        return self.generate_pose(scene, trajector, reference, n_frames).trajectory

