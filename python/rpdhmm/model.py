"""Trained verbs: generation in new scenes, recognition, and the model file.

A :class:`VerbModel` is what the learner (:mod:`rpdhmm.learner`) produces
for one verb: the frame type, the left-to-right HMM trained in that
intrinsic frame, the generation durations (eq. 9) and the delta windows. A
:class:`Model` holds several verbs and is saved as one JSON file.

Generation (Sec. IV, eq. 10-15, 24): build the frame of the verb's type from
the trajector's current position and the reference, move the HMM to the world
(eq. 12-14; ``anchoring``), pin the start (eq. 15; ``pin``), expand the states
along the durations and solve eq. 24 (:mod:`rpdhmm.generator`).

A pose verb (:attr:`VerbModel.has_orientation`, SPEC §9) was learned from
demonstrations with orientations: its static vector is ``[x, v]``, ``v`` the
orientation relative to the frame in the tangent space about
:attr:`VerbModel.tangent_point`; generation takes the trajector's current
orientation and returns the generated ones (:attr:`Generated.orientation`).

Recognition: for every verb and every reference candidate of the scene, the
observed trajectory is put into that candidate's frame and scored by the
verb's HMM; pairs are ranked by log-likelihood per frame (the paper's
recognition, its ref. [9]).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import limits
from ._inputs import DuplicateKeyError, InputFileError, loads_json, read_text
from ._io import atomic_write_text
from ._validation import as_trajectory, fail
from .data import Scene
from .delta import as_windows
from .frames import (
    CENTER,
    FRAME_TYPES,
    START_FRAME_AXES,
    START_PINS,
    X0,
    FrameType,
    resolve_reference,
)

__all__ = [
    "MODEL_FORMAT",
    "MODEL_VERSION",
    "Generated",
    "Model",
    "ModelFormatError",
    "Recognition",
    "VerbModel",
]

MODEL_FORMAT = "rpdhmm-model"
MODEL_VERSION = 5


class ModelFormatError(ValueError):
    """A model file that cannot be read: not a model, another version, or damaged."""


@dataclass
class Generated:
    """A generated trajectory and its uncertainty (eq. 24)."""

    #: (T, m) the maximum-likelihood trajectory x̂
    trajectory: np.ndarray
    #: (T, m, m) covariance of each position, diagonal blocks of (Wᵀ P W)⁻¹
    covariance: np.ndarray
    #: (K, T, m) trajectories drawn from N(x̂, (Wᵀ P W)⁻¹); K may be 0
    samples: np.ndarray
    verb: str = ""
    #: the reference it was generated at (a C5 or C6 verb's: a pair of object ids)
    reference: Any = None
    #: (T, 4) unit quaternions (w, x, y, z) of a pose verb, ``q = frame ∘ μ Exp(v)``
    #: of the generated tangent coordinates v (SPEC §9); None for a position verb
    orientation: np.ndarray | None = None
    #: (K, T, 4) the orientations of the drawn samples; None for a position verb
    orientation_samples: np.ndarray | None = None


@dataclass(frozen=True)
class Recognition:
    """One (verb, reference) hypothesis for an observed trajectory."""

    verb: str
    #: an object id, "x0" or "center"; for a C5 or C6 verb a pair of object ids (a tuple)
    reference: Any
    #: forward log-likelihood per feature frame
    loglik_per_frame: float


def _obstacles(scene: Scene, trajector: str, reference: str, clearance: Any,
               fn: str) -> list:
    """The scene's objects other than the trajector and the reference as
    obstacles of ``clearance`` (a radius, or {object id: radius})."""
    from .generator import Obstacle

    if clearance is None:
        return []
    kept = (trajector, *(reference if isinstance(reference, tuple) else (reference,)))
    others = [k for k in scene.objects if k not in kept]
    if isinstance(clearance, Mapping):
        for k in clearance:
            if k not in scene.objects:
                fail(fn, "clearance", f"object ids of the scene {list(scene.objects)}",
                     repr(k))
            if k in kept:
                fail(fn, "clearance", "radii for objects other than the trajector and the "
                     "reference", repr(k))
        radii = dict(clearance)
    else:
        radii = {k: clearance for k in others}
    out = []
    for k, r in radii.items():
        try:
            out.append(Obstacle(scene.objects[k], r, name=k))
        except (TypeError, ValueError):
            fail(fn, "clearance", "a radius > 0 (or a mapping {object id: radius > 0})",
                 f"{r!r} for {k!r}")
    return out


#: ``pin`` of :meth:`VerbModel.generate`: "exact" (the first frame on the
#: trajector, at rest) or one of :data:`rpdhmm.frames.START_PINS` (eq. 15).
GENERATION_PINS: tuple[str, ...] = ("exact", *START_PINS)
#: ``timing`` of :meth:`VerbModel.generate`: "scene" (the state durations
#: follow the scene's start-to-reference distance as learned,
#: :attr:`VerbModel.timing`) or "average" (the training average, eq. 9).
GENERATION_TIMINGS: tuple[str, ...] = ("scene", "average")


@dataclass
class VerbModel:
    """One learned verb (eq. 8-9)."""

    verb: str
    #: "C1" .. "C4"
    type: str
    #: the HMM in the intrinsic frame (rpdhmm.hmm.LeftToRightHMM, fitted)
    hmm: Any
    windows: tuple[tuple[float, ...], ...]
    #: what the learner found: references of the training demonstrations, scores, ...
    training: dict[str, Any] = field(default_factory=dict)
    #: per state, the positions relative to the trajector's start in the
    #: intrinsic frame: ``(means (N, m), covariances (N, m, m))``, or None
    #: (C3, whose frame starts there, and models from version-1 files)
    start_frame: tuple[np.ndarray, np.ndarray] | None = None
    #: a pose verb's tangent point μ (4,), a unit quaternion: its static vector
    #: is [x, v], v = Log(μ⁻¹ q_rel) the orientation relative to the verb's
    #: frame (SPEC §9, docs/orientation.md); None for a position verb
    tangent_point: np.ndarray | None = None
    #: what a pose verb's orientation is relative to: "frame" (the frame's
    #: axes) or "start" (the turn since the trajector's start orientation, in
    #: the frame's axes; docs/orientation.md); unused for a position verb
    orientation_relative_to: str = "frame"
    #: for a pose verb learned relative to the frame, the tangent point of its
    #: orientations relative to the start: :attr:`start_frame` then holds that
    #: orientation beside the position, (N, 6) and (N, 6, 6), in the tangent
    #: space about it (the model's code maps either way round); else None
    start_tangent_point: np.ndarray | None = None
    #: whether the verb's C1 frame turns with the reference object's heading
    #: where the scene gives the object's orientation (docs/frames.md): True
    #: for a C1 verb learned from scenes with object orientations; a verb
    #: learned without them keeps the world's axes whatever a scene gives
    object_heading: bool = False
    #: the demonstrations' mean first step (frame 1 minus frame 0) in the
    #: verb's frame, (m,): the exact start's second frame (docs/constraints.md);
    #: None for models from files without it (the exact start is then at rest)
    start_step: np.ndarray | None = None
    #: how the state durations follow the scene: ``(slopes (N,), s̄)``, the
    #: frames each state gains per unit of the distance s from the
    #: trajector's start to the reference (the scene centre for C4) beyond
    #: the demonstrations' mean distance s̄ (rpdhmm.learner._scene_timing);
    #: None: the training average in every scene (eq. 9; C3 verbs, models
    #: from files without it)
    timing: tuple[np.ndarray, float] | None = None
    #: the axes :attr:`start_frame` is in: "frame" (the verb's frame's) or
    #: "camera" (the world's; rotated into the frame of each generation)
    start_frame_axes: str = "frame"

    @property
    def n_states(self) -> int:
        return int(self.hmm.means_.shape[0])

    @property
    def has_orientation(self) -> bool:
        """Whether this is a pose verb (position and orientation, m = 3)."""
        return self.tangent_point is not None

    @property
    def dim(self) -> int:
        """m, the dimension of a position (3 for a pose verb)."""
        if self.tangent_point is not None:
            return 3
        return int(self.hmm.means_.shape[1]) // len(self.windows)

    @property
    def durations(self) -> np.ndarray:
        """d_i of eq. 9 (integers), the generation state sequence's durations
        with the training average timing (``timing="average"``)."""
        return self.hmm.generation_durations()

    def durations_in(self, scene: Scene, trajector: str, reference: str | None = None, *,
                     timing: str = "scene") -> np.ndarray:
        """The durations (integers) this verb generates with for ``trajector``
        in ``scene``: with ``timing="scene"`` (the default) each state's mean
        duration moved by :attr:`timing` for the scene's start-to-reference
        distance (a state keeps at least one frame), else :attr:`durations`."""
        fn = "durations_in"
        self._check_timing(timing, fn)
        if not isinstance(scene, Scene):
            fail(fn, "scene", "a rpdhmm.Scene", type(scene).__name__, TypeError)
        if trajector not in scene.objects:
            fail(fn, "trajector", f"one of the scene's objects {list(scene.objects)}",
                 repr(trajector))
        x_ref, _ = self._reference_point(scene, trajector, reference, fn)
        return self._durations_at(np.asarray(scene.objects[trajector], dtype=float), x_ref,
                                  scene.center, timing, fn)

    def num_frames_in(self, scene: Scene, trajector: str, reference: str | None = None, *,
                      timing: str = "scene") -> int:
        """T of a generation for ``trajector`` in ``scene`` (:meth:`durations_in`
        plus 2L'): a :class:`rpdhmm.ViaPoint`'s ``time`` indexes these frames."""
        d = self.durations_in(scene, trajector, reference, timing=timing)
        return int(np.sum(d)) + 2 * as_windows(self.windows).max_half_width

    @staticmethod
    def _check_timing(timing: Any, fn: str) -> None:
        if timing not in GENERATION_TIMINGS:
            fail(fn, "timing", f"one of {list(GENERATION_TIMINGS)}", repr(timing))

    def _durations_at(self, x_traj: np.ndarray, x_ref: Any, center: Any, timing: str,
                      fn: str = "generate") -> np.ndarray:
        point = center if self.type == "C4" else x_ref
        if timing == "average" or self.timing is None or point is None:
            return self.durations  # (C3: no reference, no distance)
        point = np.asarray(point, dtype=float)
        if point.ndim == 2:  # a pair (C5, C6): its frame stands at the midpoint
            point = point.mean(axis=0)
        slopes, s_bar = self.timing
        dist = float(np.linalg.norm(x_traj[:point.shape[0]] - point))
        mean = np.asarray(self.hmm.durations_, dtype=float)
        d = mean + slopes * (dist - s_bar)
        # a state the average visits keeps at least one frame
        d = np.floor(np.where(np.floor(mean + 0.5) >= 1, np.maximum(d, 1.0),
                              np.floor(mean + 0.5)) + 0.5)
        frames = float(np.sum(d))
        if not frames <= limits.MAX_GENERATED_FRAMES:
            fail(fn, "scene", f"a start {dist:.6g} from the reference that this verb's timing "
                 f"turns into at most {limits.MAX_GENERATED_FRAMES} frames "
                 "(rpdhmm.limits.MAX_GENERATED_FRAMES; timing='average' keeps the training "
                 "durations)", f"{frames:.6g} frames")
        return d.astype(np.int64)

    def _full_covars(self) -> np.ndarray:
        c = np.asarray(self.hmm.covars_)
        if c.ndim == 2:
            return np.stack([np.diag(v) for v in c])
        return c

    @property
    def min_frames(self) -> int:
        """The fewest frames a trajectory needs to be scored by this verb: one
        feature frame per state of the left-to-right model, plus the frames the
        delta windows take at the two ends (2 with the standard windows), so
        12 for 10 states."""
        return 2 * as_windows(self.windows).max_half_width + max(1, self.n_states)

    def _reference_point(self, scene: Scene, trajector: str, reference: str | None,
                         function: str) -> tuple[np.ndarray | None, str | None]:
        """``(x_ref, name)`` of :func:`rpdhmm.frames.resolve_reference`; a pair
        that defines no frame of this verb's type is refused here, naming it."""
        name, x_ref = resolve_reference(self.type, scene, trajector, reference,
                                        verb=self.verb, function=function)
        if x_ref is not None and FrameType(self.type).reference_count == 2:
            from .frames import make_frame

            frame = make_frame(self.type, scene.objects[trajector][:x_ref.shape[1]], x_ref)
            if not frame.valid:
                fail(function, "reference", f"two landmarks that define a {self.type} frame",
                     f"{name!r}: {frame.why}")
        return x_ref, name

    def _heading(self, scene: Scene, reference: str | None) -> float | None:
        """The heading the verb's frame takes at ``reference`` in ``scene``:
        the object's (:func:`rpdhmm.frames.object_heading`) for a verb that
        follows headings and an object with an orientation, else None."""
        if not self.object_heading or reference is None:
            return None
        from .frames import reference_heading

        return reference_heading(scene, reference)

    def _why_min(self) -> str:
        edge = self.min_frames - max(1, self.n_states)
        return (f"verb {self.verb!r} has {self.n_states} states: a trajectory spends at least "
                f"one feature frame in each, and the delta windows take {edge} more")

    def _check_orientation(self, orientation: Any, function: str, argument: str,
                           frames: int | None = None) -> np.ndarray | None:
        """``orientation`` as unit quaternions for a pose verb ((4,), or (T, 4)
        with ``frames``); refused for a position verb, required for a pose verb."""
        from .orientation import as_quaternions

        if not self.has_orientation:
            if orientation is not None:
                fail(function, argument, f"no orientation (verb {self.verb!r} was learned "
                     "from positions only)", "an orientation")
            return None
        shape = (4,) if frames is None else (frames, 4)
        if orientation is None:
            fail(function, argument, f"the trajector's orientation, a unit quaternion "
                 f"(w, x, y, z) of shape {shape} (verb {self.verb!r} has orientation)", "None")
        q = as_quaternions(orientation, function, argument)
        if q.shape != shape:
            fail(function, argument, f"a unit quaternion (w, x, y, z) of shape {shape}",
                 f"shape {q.shape}")
        return q

    def generate(self, scene: Scene, trajector: str, reference: str | None = None, *,
                 anchoring: str = "origin", pin: str = "exact", start_frame: bool = True,
                 eps: float = 1e-4, samples: int = 0, seed: int | None = None,
                 orientation: Any = None, via: Any = None,
                 start_velocity: Any = None, clearance: Any = None, timing: str = "scene",
                 _prefix: Any = None) -> Generated:
        """A trajectory of this verb for ``trajector`` in ``scene`` (Sec. IV).

        ``reference``: the landmark's object id for C1 and C2 (the other
        candidates of eq. 7 are ``"center"`` and, for C1, ``"x0"``, the
        trajector's own position); for C5 and C6 the pair of landmarks, two object
        ids (in either order: the frame is the same); not used by C3 and C4, but even there a name
        must be one of the scene's candidates (:func:`rpdhmm.frames.resolve_reference`).
        The trajector's own id is refused (for C1 that position is ``"x0"``).
        ``anchoring`` "origin" (default) or "paper" (eq. 12); ``pin`` "exact"
        (default, below), "frame" (feature frame 0 held at the start with
        variance ``eps``), "state" (the paper's eq. 15) or "none"; ``eps`` the
        pinned position variance.
        ``start_frame`` (default True): multiply every state by its learned
        position Gaussian relative to the start (:func:`rpdhmm.frames.with_start_frame`;
        no effect without :attr:`start_frame`, which C3 verbs do not have); False is the paper's
        plain generation. ``samples`` trajectories are drawn from the
        trajectory distribution.

        ``orientation``: for a pose verb (:attr:`has_orientation`), the
        trajector's current orientation, a unit quaternion (w, x, y, z), required;
        the start's tangent coordinates are pinned beside its position (with
        the same ``eps``, in rad²) and :attr:`Generated.orientation` holds the
        generated orientations. A position verb refuses one.

        A verb learned with object orientations (:attr:`object_heading`)
        turns its C1 frame with the reference's heading where ``scene``
        gives the reference's orientation (docs/frames.md).

        ``pin="exact"`` (default): the first frame is the trajector's position
        exactly (a pose verb's orientation too) and the first step is
        ``start_velocity`` (per frame), or by default the demonstrations' mean
        first step in the verb's frame (:attr:`start_step`; at rest for models
        without one): frames 0 and 1 are fixed, and the rest follows the
        model without the "frame" pin.
        ``via``: :class:`rpdhmm.ViaPoint` conditions (positions and
        velocities at frames, hard or soft, in the world or in the verb's
        frame; docs/constraints.md); the mean, covariance and samples are
        conditioned on them. The number of frames is fixed by the durations:
        :meth:`num_frames_in` for this scene.

        ``timing``: "scene" (default) lets each state's duration follow the
        scene's start-to-reference distance as the demonstrations' did
        (:attr:`timing`, learned; a verb without it, and C3, keep the
        average), "average" the training average whatever the scene (eq. 9).

        ``clearance``: keep the trajectory's positions away from the scene's
        other objects (all but the trajector and the reference): a radius for
        every one of them, or a mapping {object id: radius} for some. The
        result is the most likely trajectory under the model, the start and
        ``via`` whose every free frame keeps that distance (an active set of
        tangent half-spaces, docs/constraints.md); its covariance and samples
        are conditioned on the active ones.
        """
        from .frames import generation_input
        from .generator import TrajectoryDistribution

        fn = "generate"
        if not isinstance(scene, Scene):
            fail(fn, "scene", "a rpdhmm.Scene", type(scene).__name__, TypeError)
        if trajector not in scene.objects:
            fail(fn, "trajector", f"one of the scene's objects {list(scene.objects)}",
                 repr(trajector))
        if scene.m != self.dim:
            fail(fn, "scene", f"positions of dimension {self.dim} (the model's)",
                 f"dimension {scene.m}")
        if not isinstance(start_frame, (bool, np.bool_)):
            fail(fn, "start_frame", "True or False", repr(start_frame), TypeError)
        q_start = self._check_orientation(orientation, fn, "orientation")
        if pin not in GENERATION_PINS:
            fail(fn, "pin", f"one of {list(GENERATION_PINS)}", repr(pin))
        from .generator import _via_list
        via = _via_list(via, fn)
        if start_velocity is not None and pin != "exact":
            fail(fn, "start_velocity", "None (a start velocity needs pin='exact')",
                 "a velocity")
        if start_velocity is not None:
            from ._validation import as_array
            start_velocity = as_array(start_velocity, fn, "start_velocity", ndim=1)
            if start_velocity.shape != (scene.m,):
                fail(fn, "start_velocity", f"a velocity of shape ({scene.m},)",
                     f"shape {start_velocity.shape}")
        self._check_timing(timing, fn)
        x_ref, ref_name = self._reference_point(scene, trajector, reference, fn)
        x_traj = np.asarray(scene.objects[trajector], dtype=float)
        self._check_generation_size(samples, fn)  # the average, before it is rounded
        durations = self._durations_at(x_traj, x_ref, scene.center, timing, fn)
        if self.timing is not None:
            self._check_generation_size(samples, fn, durations)
        pose = {} if q_start is None else {
            "orientation": q_start, "tangent_point": self.tangent_point,
            "orientation_relative_to": self.orientation_relative_to}
        gi = generation_input(
            self.hmm.means_, self._full_covars(), durations, self.type, x_traj,
            x_ref=x_ref, center=scene.center, anchoring=anchoring,
            pin="none" if pin == "exact" else pin, eps=eps, windows=self.windows,
            start_frame=self._start_frame_at(x_traj, x_ref, scene.center, q_start,
                                             self._heading(scene, ref_name))
            if start_frame else None,
            heading=self._heading(scene, ref_name), **pose,
        )
        n_frames = int(np.sum(durations)) + 2 * as_windows(self.windows).max_half_width
        conditions = self._conditions(via, pin, x_traj, start_velocity, q_start, gi, n_frames,
                                      fn)
        obstacles = _obstacles(scene, trajector, ref_name, clearance, fn)
        try:
            dist = TrajectoryDistribution.from_states(gi.means, gi.precisions, gi.state_index,
                                                      self.windows, via=conditions,
                                                      obstacles=obstacles, prefix=_prefix)
        except ValueError as e:
            text = str(e)
            if "argument 'prefix'" in text:
                fail(fn, "executed", text.split("expected ", 1)[-1].split(", got")[0],
                     text.split(", got ", 1)[-1])
            if "argument 'obstacles'" in text:
                fail(fn, "clearance", text.split("expected ", 1)[-1].split(", got")[0],
                     text.split(", got ", 1)[-1])
            if "argument 'conditions'" not in text:
                raise
            fail(fn, "via", "via-points that the trajectory can meet together",
                 text.split("got ", 1)[-1] + " (" + text.split("expected ", 1)[-1].split(
                     ", got")[0] + ")")

        draws = dist.sample(samples, seed if samples else 0)
        if q_start is None:
            return Generated(np.array(dist.mean), dist.covariance_blocks(), draws, self.verb,
                             ref_name)
        from .orientation import from_tangent, orientation_to_world

        mean = np.array(dist.mean)
        mu = self.tangent_point

        start = q_start if self.orientation_relative_to == "start" else None

        def world(v: np.ndarray) -> np.ndarray:
            return orientation_to_world(from_tangent(v, mu), gi.frame, start)

        return Generated(mean[:, :3], dist.covariance_blocks()[:, :3, :3], draws[..., :3],
                         self.verb, ref_name, world(mean[:, 3:]),
                         world(draws[..., 3:]) if len(draws) else np.zeros((0, len(mean), 4)))

    def replan(self, scene: Scene, trajector: str, reference: str | None = None, *,
               executed: Any = None, time: int | None = None, position: Any = None,
               velocity: Any = None, **kwargs: Any) -> Generated:
        """The rest of a motion under way, for a scene that has changed
        (docs/constraints.md).

        ``scene``: where the objects are now, with the trajector where the
        motion started (the frame is built from that start, as in
        :meth:`generate`). Either ``executed`` (k, m): the positions of frames
        0 .. k-1 as executed, all fixed; or ``time``, ``position`` and
        optionally ``velocity`` (per frame): the current state at frame
        ``time``. The trajectory returned has all :meth:`num_frames_in` frames
        (for the scene as it is now):
        the executed ones as given, the rest joining them smoothly and
        following the scene as it is now. Other keyword arguments as for
        :meth:`generate` (``via`` after the executed frames, ``clearance``,
        ``orientation`` ...); ``pin`` defaults to "frame" (the executed frames
        hold the start)."""
        from ._validation import as_array
        from .generator import ViaPoint, _via_list

        fn = "replan"
        kwargs.setdefault("pin", "frame")
        if executed is not None:
            if time is not None or position is not None or velocity is not None:
                fail(fn, "executed", "either executed or time/position/velocity",
                     "both")
            x = as_array(executed, fn, "executed", ndim=2)
            if x.shape[1] != scene.m:
                fail(fn, "executed", f"positions of {scene.m} coordinates",
                     f"shape {x.shape}")
            return self.generate(scene, trajector, reference, _prefix=x, **kwargs)
        if time is None or position is None:
            fail(fn, "time", "the current frame index and position (or executed)",
                 "neither" if time is None and position is None else "only one")
        now = ViaPoint(time, position, velocity=velocity)
        via = [*_via_list(kwargs.pop("via", None), fn), now]
        return self.generate(scene, trajector, reference, via=via, **kwargs)

    @property
    def num_frames(self) -> int:
        """T with the training average timing (the durations' sum plus 2L');
        in a given scene :meth:`num_frames_in`, into whose frames a
        :class:`rpdhmm.ViaPoint`'s ``time`` indexes."""
        return int(np.sum(self.durations)) + 2 * as_windows(self.windows).max_half_width

    def _conditions(self, via: list, pin: str, x_traj: np.ndarray, start_velocity: Any,
                    q_start: Any, gi: Any, n_frames: int, fn: str) -> list:
        """The via-points in the generated coordinates (world positions, a
        pose verb's tangent coordinates after them), with the exact start."""
        from .generator import ViaPoint

        m = x_traj.shape[0]
        frame = gi.frame
        out = []
        for n, v in enumerate(via):
            if v.frame == "world":
                out.append(v)
                continue
            if frame is None or not frame.valid:
                fail(fn, "via", "a frame to map via-points in the verb's frame from",
                     f"an invalid frame ({getattr(frame, 'why', '')})")
            R, o = np.asarray(frame.R), np.asarray(frame.origin)
            for name, vec in (("position", v.position), ("velocity", v.velocity)):
                if vec is not None and vec.shape[0] != m:
                    fail(fn, "via", f"a {name} of {m} coordinates in the verb's frame",
                         f"{vec.shape[0]} in via-point {n}")
            out.append(ViaPoint(
                v.time,
                None if v.position is None else R @ v.position + o,
                None if v.velocity is None else R @ v.velocity,
                None if v.covariance is None else R @ v.covariance @ R.T,
                None if v.velocity_covariance is None else R @ v.velocity_covariance @ R.T))
        if pin == "exact":
            for n, v in enumerate(via):
                t = v.time + n_frames if v.time < 0 else v.time
                if v.position is not None and t in (0, 1):
                    fail(fn, "via", "no position at frames 0 and 1 (pin='exact' puts the "
                         "start there; pin='frame' leaves them free)",
                         f"time {v.time} in via-point {n}")
            # frame 0 on the trajector; frame 1 one step on: the step given, else
            # the demonstrations' first step turned into this frame, else at rest
            if start_velocity is not None:
                step = start_velocity
            elif self.start_step is not None and frame is not None and frame.valid:
                step = np.asarray(frame.R) @ self.start_step
            else:
                step = np.zeros(m)
            x0 = x_traj
            if q_start is not None:
                from .orientation import orientation_to_frame, to_tangent

                start = q_start if self.orientation_relative_to == "start" else None
                v0 = to_tangent(orientation_to_frame(q_start, frame, start), self.tangent_point)
                x0 = np.concatenate([x0, v0])
            out = [*out, ViaPoint(0, x0), ViaPoint(1, x_traj + step)]
        from .generator import conditions_arrays

        # checked here, so that errors name generate and the user's via-point
        w = as_windows(self.windows)
        conditions_arrays(out, n_frames, np.asarray(gi.means).shape[1] // w.count, w, fn)
        return out

    def _start_frame_at(self, x_traj: np.ndarray, x_ref: Any, center: Any, q_start: Any,
                        heading: float | None = None):
        """The start frame for a generation: as learned, or, for a pose verb
        with an orientation part in its start frame (:attr:`start_tangent_point`),
        that part mapped for this start to the model's tangent coordinates
        (linearised about each state's mean: the covariance by the map's
        Jacobian)."""
        from .frames import make_frame

        if self.start_frame is not None and self.start_frame_axes == "camera":
            # the relative positions in the camera's axes, into this frame's: Rᵀ μ, Rᵀ Σ R
            frame = make_frame(self.type, x_traj, x_ref, center, heading)
            if not frame.valid:  # generation_input says why
                return self.start_frame
            R = np.asarray(frame.R)
            sm, sc = (np.asarray(a, dtype=float) for a in self.start_frame)
            return sm @ R, R.T @ sc @ R
        if self.start_frame is None or self.start_tangent_point is None or q_start is None:
            return self.start_frame
        from .orientation import (
            from_tangent,
            orientation_to_frame,
            orientation_to_world,
            to_tangent,
        )

        frame = make_frame(self.type, x_traj, x_ref, center, heading)
        if not frame.valid:  # generation_input says why
            return self.start_frame[0][:, :3], self.start_frame[1][:, :3, :3]
        mu, mu_s = self.tangent_point, self.start_tangent_point
        # the part is in the other coordinates: relative to the start if the
        # model's are relative to the frame, and the other way round
        model_start = q_start if self.orientation_relative_to == "start" else None
        part_start = None if model_start is not None else q_start

        def model_coordinates(w: np.ndarray) -> np.ndarray:
            world = orientation_to_world(from_tangent(w, mu_s), frame, part_start)
            return to_tangent(orientation_to_frame(world, frame, model_start), mu)

        sm, sc = (np.asarray(a, dtype=float) for a in self.start_frame)
        w = sm[:, 3:]
        h = 1e-6
        J = np.stack([(model_coordinates(w + h * e) - model_coordinates(w - h * e)) / (2 * h)
                      for e in np.eye(3)], axis=2)  # (N, 3, 3): d v / d w
        v0 = to_tangent(orientation_to_frame(q_start, frame, model_start), mu)
        means = np.hstack([sm[:, :3], model_coordinates(w) - v0])
        A = np.zeros((len(sm), 6, 6))
        A[:, :3, :3] = np.eye(3)
        A[:, 3:, 3:] = J
        covars = A @ sc @ A.transpose(0, 2, 1)
        return means, 0.5 * (covars + covars.transpose(0, 2, 1))

    def _check_generation_size(self, samples: Any, function: str,
                               durations: Any = None) -> None:
        """Refuse, before any allocation, a trajectory longer than
        :data:`rpdhmm.limits.MAX_GENERATED_FRAMES` or more sampled positions
        than :data:`rpdhmm.limits.MAX_SAMPLED_FRAMES` (``durations``: this
        generation's, else the training average)."""
        if durations is None:
            durations = getattr(self.hmm, "durations_", None)
        if durations is None:  # generation_durations() says what is missing
            return
        frames = _generated_frames(durations, self.windows)
        if frames > limits.MAX_GENERATED_FRAMES:
            fail(function, "durations", f"a model whose durations generate at most "
                 f"{limits.MAX_GENERATED_FRAMES} frames (rpdhmm.limits.MAX_GENERATED_FRAMES)",
                 f"{frames:.6g} frames (verb {self.verb!r})")
        if (isinstance(samples, (int, np.integer)) and not isinstance(samples, bool)
                and samples * frames > limits.MAX_SAMPLED_FRAMES):
            fail(function, "samples", f"at most {int(limits.MAX_SAMPLED_FRAMES // frames)} "
                 f"samples of this verb's {frames:.0f} frames (rpdhmm.limits.MAX_SAMPLED_FRAMES "
                 f"= {limits.MAX_SAMPLED_FRAMES} positions)", str(samples))

    def candidates(self, scene: Scene, trajector: str) -> dict[Any, np.ndarray]:
        """Reference candidates of eq. 7 in ``scene`` for this verb's type; for
        C5 and C6 every unordered pair of objects other than the trajector, keyed by
        the pair (a tuple), each (2, m)."""
        name = FrameType(self.type).fixed_reference
        if name is not None:
            point = scene.objects[trajector] if name == X0 else scene.center
            return {name: np.asarray(point, dtype=float)}
        if FrameType(self.type).reference_count == 2:
            others = [k for k in scene.objects if k != trajector]
            return {(a, b): np.array([scene.objects[a], scene.objects[b]], dtype=float)
                    for i, a in enumerate(others) for b in others[i + 1:]}
        out = {k: np.asarray(v, dtype=float) for k, v in scene.objects.items() if k != trajector}
        out[CENTER] = np.asarray(scene.center, dtype=float)
        return out

    def score_references(self, scene: Scene, trajector: str, trajectory: np.ndarray,
                         orientation: Any = None) -> dict[str, float]:
        """Log-likelihood per feature frame of ``trajectory`` in the frame of each
        reference candidate (invalid candidates are left out). A pose verb
        needs the observed ``orientation`` (T, 4) too; a position verb refuses it."""
        from .frames import candidate_features, candidate_pose_features

        w = as_windows(self.windows)
        x = as_trajectory(trajectory, "recognize", "trajectory", m=self.dim)
        q = self._check_orientation(orientation, "recognize", "orientation", x.shape[0])
        if x.shape[0] < self.min_frames:
            fail("recognize", "trajectory",
                 f"at least {self.min_frames} frames ({self._why_min()})", f"{x.shape[0]} frames")
        cands = self.candidates(scene, trajector)
        if not cands:  # a pair type in a scene of fewer than two other objects
            return {}
        names = list(cands)
        xi = w.features(x)
        points = np.array([cands[n] for n in names])
        turn = [self._heading(scene, n) for n in names]
        headings = (None if all(h is None for h in turn)
                    else np.array([math.nan if h is None else h for h in turn]))
        if q is None:
            cf = candidate_features(xi, self.type, x[0], points, scene.center, w, headings)
        else:
            cf = candidate_pose_features(xi, q, self.type, x[0], points, self.tangent_point,
                                         scene.center, w, self.orientation_relative_to,
                                         headings)
        keep = [i for i, ok in enumerate(cf.valid) if ok]
        if not keep:
            return {}
        seqs = [cf.features[i] for i in keep]
        ll = self.hmm.score_sequences(np.concatenate(seqs), [len(s) for s in seqs])
        return {names[i]: float(v) / xi.shape[0] for i, v in zip(keep, ll)}

    # ------------------------------------------------------------------ file form
    def _file_version(self) -> int:
        """The model file version this verb needs: 5 for a start frame in the
        camera's axes or a 2-D verb that turns with headings, 4 for a verb
        with two references (C5, C6), 3 for one with timing, else 2."""
        if self.start_frame_axes == "camera" or (self.object_heading and self.dim == 2):
            return 5
        if FrameType(self.type).reference_count == 2:
            return 4
        return 3 if self.timing is not None else 2

    def to_dict(self) -> dict[str, Any]:
        h = self.hmm
        return {
            "verb": self.verb,
            "type": self.type,
            "windows": [list(w) for w in self.windows],
            "hmm": {
                "params": h.get_params(),
                "means": np.asarray(h.means_).tolist(),
                "covars": np.asarray(h.covars_).tolist(),
                "transmat": np.asarray(h.transmat_).tolist(),
                "durations": np.asarray(h.durations_).tolist(),
            },
            "training": _jsonable(self.training),
            **({} if self.start_frame is None else {"start_frame": {
                "means": np.asarray(self.start_frame[0]).tolist(),
                "covars": np.asarray(self.start_frame[1]).tolist(),
            }}),
            **({} if self.tangent_point is None else {"orientation": {
                "tangent_point": np.asarray(self.tangent_point).tolist(),
                "relative_to": self.orientation_relative_to,
                **({} if self.start_tangent_point is None else {
                    "start_tangent_point": np.asarray(self.start_tangent_point).tolist()}),
            }}),
            **({"object_heading": True} if self.object_heading else {}),
            **({} if self.start_frame_axes == "frame" else {
                "start_frame_axes": self.start_frame_axes}),
            **({} if self.start_step is None else {
                "start_step": np.asarray(self.start_step, dtype=float).tolist()}),
            **({} if self.timing is None else {"timing": {
                "slopes": np.asarray(self.timing[0], dtype=float).tolist(),
                "distance": float(self.timing[1])}}),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "model") -> VerbModel:
        from .hmm import LeftToRightHMM

        try:
            h = d["hmm"]
            hmm = LeftToRightHMM.from_params(
                np.asarray(h["means"], dtype=float), np.asarray(h["covars"], dtype=float),
                np.asarray(h["transmat"], dtype=float),
                **{k: v for k, v in h["params"].items() if k != "n_states"},
            )
            hmm.durations_ = np.asarray(h["durations"], dtype=float)
            windows = tuple(tuple(float(c) for c in w) for w in d["windows"])
            as_windows(windows)
            verb, kind = str(d["verb"]), str(d["type"])
        except (KeyError, TypeError, AttributeError) as err:
            raise ModelFormatError(f"rpdhmm.load_model: {where}: missing or malformed field "
                                   f"{err}") from None
        except (ValueError, OverflowError) as err:
            raise ModelFormatError(f"rpdhmm.load_model: {where}: {err}") from None
        if kind not in FRAME_TYPES:
            raise ModelFormatError(f"rpdhmm.load_model: {where}: field 'type': expected one of "
                                   f"{', '.join(FRAME_TYPES)}, got {kind!r}")
        if hmm.durations_.shape != (hmm.means_.shape[0],):
            raise ModelFormatError(f"rpdhmm.load_model: {where}: field 'durations': expected "
                                   f"{hmm.means_.shape[0]} values, got {hmm.durations_.shape}")
        if not np.all(np.isfinite(hmm.durations_) & (hmm.durations_ >= 0)):
            raise ModelFormatError(f"rpdhmm.load_model: {where}: field 'durations': expected "
                                   f"finite durations >= 0, got {hmm.durations_.tolist()}"[:300])
        D, K = hmm.means_.shape[1], len(windows)
        tangent, relative_to, start_tangent = _tangent_point_of(d.get("orientation"), where)
        if tangent is not None and D != 6 * K:
            raise ModelFormatError(f"rpdhmm.load_model: {where}: field 'orientation': expected "
                                   f"a pose verb's means of D = 6 K = {6 * K} (K = {K} windows "
                                   f"of [x, v]), got D = {D}")
        if tangent is None and (D % K or D // K not in (2, 3)):
            raise ModelFormatError(f"rpdhmm.load_model: {where}: field 'windows': expected K "
                                   f"windows with D = K m (m = 2 or 3) for means of D = {D}, "
                                   f"got K = {K}")
        training = d.get("training", {})
        if not isinstance(training, Mapping):
            raise ModelFormatError(f"rpdhmm.load_model: {where}: field 'training': expected an "
                                   f"object, got {type(training).__name__}")
        _check_training(training, where, kind)
        m = 3 if tangent is not None else D // K
        heading = d.get("object_heading", False)
        if not isinstance(heading, bool) or (heading and kind != "C1"):
            raise ModelFormatError(f"rpdhmm.load_model: {where}: field 'object_heading': "
                                   "expected true or false (true only for a C1 verb), got "
                                   f"{_describe_json(heading)} for a {m}-D {kind} verb")
        axes = d.get("start_frame_axes", "frame")
        if axes not in START_FRAME_AXES or (axes != "frame" and d.get("start_frame") is None):
            raise ModelFormatError(f"rpdhmm.load_model: {where}: field 'start_frame_axes': "
                                   f"expected one of {', '.join(START_FRAME_AXES)} (not "
                                   "'camera' without a 'start_frame'), got "
                                   f"{_describe_json(axes)}")
        step = d.get("start_step")
        if step is not None:
            if (not isinstance(step, list) or len(step) != m
                    or not all(_is_number(v) and math.isfinite(float(v)) for v in step)):
                raise ModelFormatError(f"rpdhmm.load_model: {where}: field 'start_step': "
                                       f"expected {m} finite numbers, got "
                                       f"{_describe_json(step)}"[:300])
            step = np.asarray(step, dtype=float)
        timing = _timing_of(d.get("timing"), hmm.means_.shape[0], where)
        if timing is not None and kind == "C3":
            raise ModelFormatError(f"rpdhmm.load_model: {where}: field 'timing': expected none "
                                   "for a C3 verb (its frame starts at the trajector: no "
                                   "distance to follow), got one")
        return cls(verb, kind, hmm, windows, dict(training),
                   _start_frame_of(d.get("start_frame"), hmm.means_.shape[0],
                                   m + (3 if start_tangent is not None else 0), where),
                   tangent, relative_to, start_tangent, heading, step, timing, axes)


def _timing_of(t: Any, n_states: int, where: str) -> tuple[np.ndarray, float] | None:
    """The optional ``timing`` field: ``{"slopes": N numbers, "distance": s̄ >= 0}``."""
    if t is None:
        return None
    ok = (isinstance(t, Mapping) and set(t) == {"slopes", "distance"}
          and isinstance(t["slopes"], list) and len(t["slopes"]) == n_states
          and all(_is_number(v) and math.isfinite(float(v)) for v in t["slopes"])
          and _is_number(t["distance"]) and math.isfinite(float(t["distance"]))
          and float(t["distance"]) >= 0)
    if not ok:
        raise ModelFormatError(f"rpdhmm.load_model: {where}: field 'timing': expected "
                               f"{{\"slopes\": {n_states} finite numbers, \"distance\": a "
                               f"finite number >= 0}}, got {_describe_json(t)}"[:300])
    return np.asarray(t["slopes"], dtype=float), float(t["distance"])


def _generated_frames(durations: np.ndarray, windows) -> float:
    """Frames generation makes from ``durations`` (eq. 9, rounded half up) and
    the windows' margins; a float, so that huge durations cannot overflow."""
    half = max((len(w) - 1) // 2 for w in windows)
    return float(np.sum(np.floor(np.asarray(durations, dtype=float) + 0.5))) + 2 * half


def _is_number(v: Any) -> bool:
    """A JSON number that converts to a float (an integer of 400 digits does not)."""
    if not isinstance(v, (int, float)) or isinstance(v, bool):
        return False
    try:
        float(v)
    except OverflowError:
        return False
    return True


#: The fields of the learner's report (``VerbModel.training``) that
#: ``rpdhmm inspect`` shows: in a file, each must have this form.
_TRAINING_FIELDS: dict[str, tuple[str, Any]] = {
    "n_demonstrations": ("an integer >= 0",
                         lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 0),
    "references": ("a list of reference names (strings, or pairs of two for C5 and C6)",
                   lambda v: isinstance(v, list) and all(
                       isinstance(r, str) or (isinstance(r, list) and len(r) == 2
                                              and all(isinstance(x, str) for x in r))
                       for r in v)),
    "demonstration_ids": ("a list of demonstration ids (strings or null)",
                          lambda v: isinstance(v, list)
                          and all(r is None or isinstance(r, str) for r in v)),
    "cv_scores": ("an object {state count: number or null}",
                  lambda v: isinstance(v, Mapping)
                  and all(s is None or _is_number(s) for s in v.values())),
}


def _check_training(training: Mapping[str, Any], where: str, kind: str) -> None:
    """The shown fields of a verb's learner report have their form (the
    report's other fields are kept as they are); the references are pairs of
    two different ids exactly for a verb of type ``kind`` C5 or C6."""
    bad = f"rpdhmm.load_model: {where}: field 'training."
    for name, (expected, ok) in _TRAINING_FIELDS.items():
        if name in training and not ok(training[name]):
            raise ModelFormatError(f"{bad}{name}': expected {expected}, got "
                                   f"{_describe_json(training[name])}")
    pairs = FrameType(kind).reference_count == 2
    for r in training.get("references") or []:
        if pairs and not (isinstance(r, list) and len(r) == 2 and r[0] != r[1]):
            raise ModelFormatError(f"{bad}references': expected pairs of two different object "
                                   f"ids for a {kind} verb, got {_describe_json(r)}")
        if not pairs and not isinstance(r, str):
            raise ModelFormatError(f"{bad}references': expected one reference name per "
                                   f"demonstration for a {kind} verb, got {_describe_json(r)}")
    refs, ids = training.get("references"), training.get("demonstration_ids")
    if refs and ids and len(refs) != len(ids):
        raise ModelFormatError(f"{bad}demonstration_ids': expected one id per reference "
                               f"({len(refs)}), got {len(ids)}")


def _describe_json(value: Any) -> str:
    """A JSON value for a message: its kind and its start."""
    if value is None:
        return "null"
    kind = ("an object" if isinstance(value, Mapping) else "a list" if isinstance(value, list)
            else "a string" if isinstance(value, str) else "a boolean"
            if isinstance(value, bool) else "a number")
    try:
        text = json.dumps(value)
    except (TypeError, ValueError):
        text = repr(value)
    return f"{kind} {text[:60]}" + ("..." if len(text) > 60 else "")


def _start_frame_of(doc: Any, n: int, m: int, where: str):
    """The optional ``start_frame`` field of a verb: checked means and covariances."""
    if doc is None:
        return None
    bad = f"rpdhmm.load_model: {where}: field 'start_frame': expected "
    if not isinstance(doc, Mapping) or "means" not in doc or "covars" not in doc:
        raise ModelFormatError(bad + "an object with 'means' and 'covars'")
    try:
        means = np.asarray(doc["means"], dtype=float)
        covars = np.asarray(doc["covars"], dtype=float)
    except (TypeError, ValueError, OverflowError) as err:
        raise ModelFormatError(bad + f"arrays of numbers ({err})"[:300]) from None
    if means.shape != (n, m) or covars.shape != (n, m, m):
        raise ModelFormatError(bad + f"means of shape ({n}, {m}) and covars of shape "
                               f"({n}, {m}, {m}), got {means.shape} and {covars.shape}")
    if not (np.all(np.isfinite(means)) and np.all(np.isfinite(covars))):
        raise ModelFormatError(bad + "finite values")
    for i, c in enumerate(covars):
        if not np.allclose(c, c.T, rtol=1e-9, atol=1e-12):
            raise ModelFormatError(bad + f"symmetric covariances, state {i} is not")
        try:
            np.linalg.cholesky(c)
        except np.linalg.LinAlgError:
            raise ModelFormatError(bad + f"positive definite covariances, state {i} is "
                                   "not") from None
    return means, covars


def _tangent_point_of(doc: Any, where: str
                      ) -> tuple[np.ndarray | None, str, np.ndarray | None]:
    """The optional ``orientation`` field of a pose verb: its tangent point, a
    unit quaternion (w, x, y, z), what the orientation is relative to
    (``relative_to``, "frame" when absent: files written before it existed),
    and the start frame's tangent point (``start_tangent_point``, optional)."""
    from .frames import ORIENTATION_RELATIVE_TO

    if doc is None:
        return None, "frame", None
    if not isinstance(doc, Mapping) or "tangent_point" not in doc:
        raise ModelFormatError(f"rpdhmm.load_model: {where}: field 'orientation': expected an "
                               f"object with 'tangent_point', got {_describe_json(doc)}")
    field = f"rpdhmm.load_model: {where}: field 'orientation.%s': expected "
    mu = _unit_quaternion_field(doc["tangent_point"], field % "tangent_point")
    relative_to = doc.get("relative_to", "frame")
    if not isinstance(relative_to, str) or relative_to not in ORIENTATION_RELATIVE_TO:
        raise ModelFormatError(f"rpdhmm.load_model: {where}: field 'orientation.relative_to': "
                               f"expected one of {list(ORIENTATION_RELATIVE_TO)}, got "
                               f"{_describe_json(relative_to)}")
    start = None
    if "start_tangent_point" in doc:
        start = _unit_quaternion_field(doc["start_tangent_point"], field % "start_tangent_point")
    return mu, relative_to, start


def _unit_quaternion_field(value: Any, bad: str) -> np.ndarray:
    try:
        q = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ModelFormatError(bad + f"4 numbers, got {_describe_json(value)}") from None
    if q.shape != (4,) or not np.all(np.isfinite(q)) or abs(np.linalg.norm(q) - 1) > 1e-6:
        raise ModelFormatError(bad + f"a unit quaternion (w, x, y, z), got {_describe_json(value)}")
    return q / np.linalg.norm(q)


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


class Model:
    """Several learned verbs, saved together as one JSON file."""

    def __init__(self, verbs: Mapping[str, VerbModel] | Iterable[VerbModel]):
        items = list(verbs.values()) if isinstance(verbs, Mapping) else list(verbs)
        self.verbs: dict[str, VerbModel] = {}
        for v in items:
            if not isinstance(v, VerbModel):
                fail("Model", "verbs", "VerbModel objects", type(v).__name__, TypeError)
            if v.verb in self.verbs:
                fail("Model", "verbs", "one model per verb", f"two for {v.verb!r}")
            self.verbs[v.verb] = v

    def __getitem__(self, verb: str) -> VerbModel:
        if verb not in self.verbs:
            fail("Model", "verb", f"one of {sorted(self.verbs)}", repr(verb))
        return self.verbs[verb]

    def __contains__(self, verb: object) -> bool:
        return verb in self.verbs

    def __iter__(self):
        return iter(self.verbs)

    def __len__(self) -> int:
        return len(self.verbs)

    def generate(self, scene: Scene, verb: str, trajector: str, reference: str | None = None,
                 **kwargs: Any) -> Generated:
        """:meth:`VerbModel.generate` of ``verb``."""
        if verb not in self.verbs:
            fail("generate", "verb", f"one of the model's verbs {sorted(self.verbs)}", repr(verb))
        return self.verbs[verb].generate(scene, trajector, reference, **kwargs)

    def recognize(self, scene: Scene, trajectory: np.ndarray,
                  trajector: str | None = None, orientation: Any = None) -> list[Recognition]:
        """(verb, reference) pairs ranked by log-likelihood per frame, best first.

        ``trajector``: the moved object's id; by default the scene object
        nearest the trajectory's first position. The trajectory needs at least
        :attr:`VerbModel.min_frames` frames of the verb with the most states
        (12 for 10 states with the standard delta windows). ``orientation``
        (T, 4): the observed orientations, for a model of pose verbs only
        (every verb is scored on the same features, so a model that mixes
        pose and position verbs cannot rank them and is refused). A verb with
        two references (C5, C6) ranks every unordered pair of the scene's other
        objects, so it has no hypothesis in a scene with fewer than two.
        """
        fn = "recognize"
        if not isinstance(scene, Scene):
            fail(fn, "scene", "a rpdhmm.Scene", type(scene).__name__, TypeError)
        pose = sorted(v for v, vm in self.verbs.items() if vm.has_orientation)
        if pose and len(pose) != len(self.verbs):
            fail(fn, "model", "verbs that all have orientation or none (their scores are "
                 "compared)", f"pose verbs {pose} beside position verbs")
        if pose and orientation is None:
            fail(fn, "orientation", f"the observed orientations (T, 4) (the model's verbs "
                 f"{pose} have orientation)", "None")
        if not pose and orientation is not None:
            fail(fn, "orientation", "no orientation (the model's verbs were learned from "
                 "positions only)", "an orientation")
        x = as_trajectory(trajectory, fn, "trajectory", m=scene.m)
        for argument, name, values in (("trajectory", "", x), *(
                ("scene", f" (object {k!r})", v) for k, v in scene.objects.items()),
                ("scene", " (center)", scene.center)):
            beyond = limits._beyond_coordinate_bound(values)
            if beyond is not None:
                fail(fn, argument, limits._coordinate_bound_text(), beyond + name)
        # Every verb scores every trajectory: the longest model sets the minimum.
        longest = max(self.verbs.values(), key=lambda vm: vm.min_frames)
        if x.shape[0] < longest.min_frames:
            fail(fn, "trajectory", f"at least {longest.min_frames} frames "
                 f"({longest._why_min()})", f"{x.shape[0]} frames")
        if trajector is None:
            ids = list(scene.objects)
            if not ids:
                fail(fn, "scene", "at least one object (the trajector)", "an empty scene")
            d = [float(np.linalg.norm(np.asarray(scene.objects[i]) - x[0])) for i in ids]
            trajector = ids[int(np.argmin(d))]
        elif trajector not in scene.objects:
            fail(fn, "trajector", f"one of the scene's objects {list(scene.objects)}",
                 repr(trajector))
        scene = scene.replace_object(trajector, x[0])
        out = []
        for name, vm in self.verbs.items():
            for ref, s in vm.score_references(scene, trajector, x, orientation).items():
                out.append(Recognition(name, ref, s))
        out.sort(key=lambda r: -r.loglik_per_frame if math.isfinite(r.loglik_per_frame)
                 else math.inf)
        return out

    # ------------------------------------------------------------------ files
    def to_dict(self) -> dict[str, Any]:
        from ._core import __version__

        return {
            "format": MODEL_FORMAT,
            # the lowest version that holds every verb: older readers keep reading the rest
            "version": max(v._file_version() for v in self.verbs.values()),
            "rpdhmm": __version__,
            "verbs": [v.to_dict() for v in self.verbs.values()],
        }

    def to_json(self) -> str:
        """The text :meth:`save` writes (``rpdhmm train -o -`` prints it)."""
        return json.dumps(self.to_dict(), allow_nan=False)

    def save(self, path: str | os.PathLike) -> None:
        """Write the model as JSON (atomically: a temporary file, then a rename;
        see :func:`rpdhmm._io.atomic_write` for links, devices and FIFOs).
        Floats are written at full precision, so load(save(m)) is exact."""
        atomic_write_text(path, self.to_json())

    @classmethod
    def load(cls, path: str | os.PathLike) -> Model:
        """Read a model file; another format, a newer version or a damaged file
        raises :class:`ModelFormatError` naming the file and the problem.

        The path must be a regular file (or a symbolic link to one) of at most
        :data:`rpdhmm.limits.MAX_INPUT_BYTES`; a key written twice in any JSON
        object is refused (it would otherwise silently take the last value)."""
        return _load_model_file(path)[0]

    @classmethod
    def _from_document(cls, doc: Any, path: Path) -> Model:
        if not isinstance(doc, dict) or doc.get("format") != MODEL_FORMAT:
            raise ModelFormatError(f"rpdhmm.load_model: {path}: field 'format': expected "
                                   f"{MODEL_FORMAT!r}, got {_field(doc, 'format')}")
        version = doc.get("version")
        if not isinstance(version, int) or isinstance(version, bool) or version < 1:
            raise ModelFormatError(f"rpdhmm.load_model: {path}: field 'version': expected an "
                                   f"integer >= 1, got {version!r}")
        if version > MODEL_VERSION:
            raise ModelFormatError(
                f"rpdhmm.load_model: {path}: field 'version': this rpdhmm reads model files "
                f"up to version {MODEL_VERSION}, got version {version} (written by rpdhmm "
                f"{doc.get('rpdhmm', 'unknown')}; upgrade rpdhmm to read it)")
        verbs = doc.get("verbs")
        if not isinstance(verbs, list) or not verbs:
            raise ModelFormatError(f"rpdhmm.load_model: {path}: field 'verbs': expected a "
                                   f"non-empty list, got {_field(doc, 'verbs')}")
        models = []
        for i, v in enumerate(verbs):
            if not isinstance(v, dict):
                raise ModelFormatError(f"rpdhmm.load_model: {path}: verbs[{i}]: expected an "
                                       f"object, got {type(v).__name__}")
            models.append(VerbModel.from_dict(v, where=f"{path}: verbs[{i}]"))
            if models[-1]._file_version() == 5 and version < 5:
                raise ModelFormatError(
                    f"rpdhmm.load_model: {path}: field 'version': expected 5 or more for a "
                    f"verb with a start frame in the camera's axes or a 2-D verb that turns "
                    f"with object headings (verbs[{i}]), got {version}")
            if FrameType(models[-1].type).reference_count == 2 and version < 4:
                raise ModelFormatError(
                    f"rpdhmm.load_model: {path}: field 'version': expected 4 or more for a "
                    f"verb of type {models[-1].type} (verbs[{i}], two references), got "
                    f"{version}")
        try:
            return cls(models)
        except ValueError as err:
            raise ModelFormatError(f"rpdhmm.load_model: {path}: {err}") from None


def _load_model_file(path: str | os.PathLike) -> tuple[Model, dict]:
    """The model in the file ``path`` and the file's JSON document."""
    path = Path(path)
    try:
        text = read_text(path, "model")
    except FileNotFoundError:
        raise ModelFormatError(f"rpdhmm.load_model: {path}: no such file") from None
    except IsADirectoryError:
        raise ModelFormatError(f"rpdhmm.load_model: {path}: a directory, not a model "
                               "file") from None
    except InputFileError as err:  # a FIFO, a device, a file beyond the size limit
        raise ModelFormatError(f"rpdhmm.load_model: {err}") from None
    except UnicodeDecodeError as err:
        raise ModelFormatError(f"rpdhmm.load_model: {path}: not a JSON model file "
                               f"({err})") from None
    try:
        doc = loads_json(text)
    except DuplicateKeyError as err:
        raise ModelFormatError(f"rpdhmm.load_model: {path}: {err}") from None
    except RecursionError:
        raise ModelFormatError(f"rpdhmm.load_model: {path}: not a model file (JSON nested "
                               "too deeply to read)") from None
    except ValueError as err:  # JSONDecodeError, and integers too long to convert
        raise ModelFormatError(f"rpdhmm.load_model: {path}: not a JSON model file "
                               f"({err})") from None
    return Model._from_document(doc, path), doc


def _field(doc: Any, name: str) -> str:
    if not isinstance(doc, dict):
        return f"a JSON {type(doc).__name__}"
    return repr(doc.get(name))[:80] if name in doc else "nothing (field missing)"
