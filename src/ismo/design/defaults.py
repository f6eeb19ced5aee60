"""The default gains of a robot: Table V for the paper arm, a contact-force design otherwise.

``ismo estimate`` without ``--gains`` (and :func:`ismo.io.gain_cache.default_gains`) runs
the ISMO with gains chosen by this rule:

* **The paper arm** (a model identical to ``robots/paper_arm.urdf``, whatever the file is
  called): Table V of the paper, :meth:`ISMOGains.paper`, which was designed for it.
* **Any other robot:** :func:`~ismo.design.rule.design_report` with a contact force
  ‖f‖ ≤ :data:`DEFAULT_CONTACT_FORCE` (20 N) at the robot's tool frame (or frames, see
  :func:`tool_frames`), the log's sample period dt (to :data:`DESIGN_DT_DIGITS`
  significant digits), :data:`DEFAULT_GAIN_SAMPLES` sampled
  configurations with seed 0, and the other settings of ``design_report`` at their
  defaults (no encoder quantisation, margin 0.25, implicit discretisation).

The design depends only on the model's dynamics and limits, dt, the disturbance set and
the sampling, so :func:`design_key` hashes exactly those (with the ismo version and
:data:`DESIGN_FORMAT`); :mod:`ismo.io.gain_cache` stores the design under that key so it
is computed once per robot and dt (about 5 s on a Panda).
"""

from __future__ import annotations

import functools
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ismo.design.sampling import DEFAULT_SAMPLES
from ismo.design.sets import Box, ContactForce
from ismo.errors import InvalidParameterError, UnsupportedModelError

if TYPE_CHECKING:
    from ismo.design.bounds import DynamicsBounds
    from ismo.design.report import DesignReport
    from ismo.model.robot import Robot

__all__ = [
    "DEFAULT_CONTACT_FORCE",
    "DEFAULT_GAIN_SAMPLES",
    "DESIGN_DT_DIGITS",
    "DESIGN_FORMAT",
    "DefaultDesign",
    "bounds_key",
    "default_design",
    "design_key",
    "is_paper_arm",
    "run_default_design",
    "tool_frames",
]

#: Bound on the contact force of the default design [N]: a light push or a held part at
#: the tool (the Panda designs of ``examples/`` and ``tests/benchmarks`` use it).
DEFAULT_CONTACT_FORCE = 20.0
#: Configurations sampled by the default design [-] (the design's own default).
DEFAULT_GAIN_SAMPLES = DEFAULT_SAMPLES
#: Seed of the default design's sampling [-].
DEFAULT_GAIN_SEED = 0
#: Significant digits of the dt the default design uses [-]: a log's robust tick
#: (1.0000018 ms for a jittered 1 kHz log) is designed for at 1 ms, so the logs of one robot
#: at one rate share one design; the gains differ by < 5e-4 relative, far inside the
#: design's margin of 0.25.
DESIGN_DT_DIGITS = 4
#: Version of the default design's rule and of its cache key; bump it when either changes.
DESIGN_FORMAT = 2


def tool_frames(robot: Robot) -> tuple[str, ...]:
    """The frames where the default design puts its contact force: the robot's tool.

    The rule, on the robot's URDF link tree (after locked joints, removed subtrees and
    payloads: a payload link is the new tip):

    1. Each link's depth is (moving joints between it and the root, all joints between
       them, fixed ones included); depths compare by the first count, then the second.
       The deepest links are leaves: the tip of the longest chain of moving joints, and of
       that chain's fixed flange or TCP frames the farthest.
    2. Deepest links behind the same last moving joint (a flange, a TCP and locked fingers
       all on the wrist) load the same joints: the first of them by name is the tool.
    3. Deepest links behind different moving joints (the two arms of talos, the two fingers
       of a Panda with unlocked finger joints) are separate tools: one frame each, ordered
       by name, and the design bounds a contact at every one of them at once.

    For example: the bare Panda (hand removed) ``panda_link8``; the Panda with its hand and
    locked fingers ``panda_hand_tcp``; ur5 ``ee_link``; talos (fixed at its root) the two
    ``gripper_*_motor_double_link``. A robot built from a Pinocchio model without a URDF
    has no fixed joints to count: rule 1 counts the moving joints only, and rule 2 takes,
    of the body frames on the same joint, the one farthest from the joint's origin (ties
    by name).

    Args:
        robot: the robot (only read).

    Returns:
        The frame names, at least one, each a frame of ``robot.model``.
    """
    model = robot.model
    moving = set(robot.joint_names)
    try:
        root = robot.urdf_info.root()
    except UnsupportedModelError:
        return _tool_frames_of_model(robot)
    parent: dict[str, tuple[str, str]] = {}
    for j in root.findall("joint"):
        p, c = j.find("parent"), j.find("child")
        if p is not None and c is not None:
            parent[str(c.get("link"))] = (str(p.get("link")), str(j.get("name")))
    best: tuple[int, int] = (-1, -1)
    tips: dict[str, list[str]] = {}  # last moving joint -> deepest links behind it
    for link in (str(el.get("name")) for el in root.iter("link")):
        n_moving = n_all = 0
        last = ""
        node = link
        while node in parent and n_all <= len(parent):
            node, joint = parent[node]
            n_all += 1
            if joint in moving:
                n_moving += 1
                last = last or joint
        depth = (n_moving, n_all)
        if depth > best:
            best, tips = depth, {}
        if depth == best and model.existFrame(link):
            tips.setdefault(last, []).append(link)
    if not tips:  # pragma: no cover - every link of a loaded URDF is a frame of its model
        return _tool_frames_of_model(robot)
    return tuple(sorted(min(links) for links in tips.values()))


def _tool_frames_of_model(robot: Robot) -> tuple[str, ...]:
    """Rule of :func:`tool_frames` on the model's body frames and moving joints only."""
    import pinocchio as pin

    model = robot.model
    tips: dict[int, list[tuple[float, str]]] = {}
    best = -1
    for frame in model.frames:
        if frame.type != pin.FrameType.BODY:
            continue
        depth = len(model.supports[int(frame.parentJoint)]) - 1
        if depth > best:
            best, tips = depth, {}
        if depth == best:
            reach = float(np.linalg.norm(frame.placement.translation))
            tips.setdefault(int(frame.parentJoint), []).append((-reach, str(frame.name)))
    return tuple(sorted(min(frames)[1] for frames in tips.values()))


def _model_text(robot: Robot) -> str:
    """The Pinocchio model in Pinocchio's text serialisation (joints, inertias, frames)."""
    return str(robot.model.saveToString())


def is_paper_arm(robot: Robot) -> bool:
    """True if ``robot``'s model is the shipped paper arm's (any file name, no edits)."""
    from ismo.model.robot import Robot as _Robot

    try:
        paper = _Robot.paper_arm()
    except Exception:  # pragma: no cover - the shipped file is always there
        return False
    if robot.nv != paper.nv or robot.joint_names != paper.joint_names:
        return False
    same_limits = all(
        np.array_equal(getattr(robot.joint_limits, k), getattr(paper.joint_limits, k))
        for k in ("lower", "upper", "velocity", "effort")
    )
    return same_limits and _model_text(robot) == _model_text(paper)


@dataclass(frozen=True)
class DefaultDesign:
    """What the default gains of a robot at a sample period are (see the module docstring).

    Attributes:
        robot: the robot's name in messages (its ``source``).
        dt: sample period [s].
        table_v: True for the paper arm: the gains are Table V, nothing is designed.
        frames: the tool frames of the contact force (empty for Table V).
        contact_force: bound on the contact force at each frame [N].
        samples: configurations sampled by the design [-].
        seed: sampling seed [-].
        key: hex SHA-256 of everything that determines the design (:func:`design_key`).
    """

    robot: str
    dt: float
    table_v: bool
    frames: tuple[str, ...]
    contact_force: float
    samples: int
    seed: int
    key: str
    quantization: float = 0.0
    position_noise: float = 0.0
    residual: tuple[float, ...] | None = None

    def sets(self) -> tuple[ContactForce | Box, ...]:
        """The disturbance sets: a contact force at each tool frame, plus the log's residual.

        The residual box [N m] is what a first pass over the log measured (model error,
        friction, contacts): the design set has to hold it, or the log is out of bounds
        throughout (:func:`ismo.io.gain_cache.default_gains`).
        """
        contacts: tuple[ContactForce | Box, ...] = tuple(
            ContactForce(self.contact_force, f) for f in self.frames
        )
        if self.residual is None:
            return contacts
        return (*contacts, Box(self.residual))

    def describe(self) -> str:
        """The disturbance set in words, e.g. ``20 N contact force at 'panda_link8'``."""
        if self.table_v:
            return "Table V of the paper"
        names = [repr(f) for f in self.frames]
        where = " and ".join([", ".join(names[:-1]), names[-1]] if len(names) > 1 else names)
        each = " each" if len(self.frames) > 1 else ""
        text = f"{self.contact_force:g} N contact force{each} at {where}"
        if self.residual is not None:
            box = ", ".join(f"{x:.3g}" for x in self.residual)
            text += f" plus the log's residual |d_j| ≤ [{box}] N m"
        if self.quantization > 0.0 or self.position_noise > 0.0:
            text += (
                f"; position resolution {self.quantization:.3g} rad, noise "
                f"{self.position_noise:.3g} rad"
            )
        return text


def _pinocchio_version() -> str:
    import pinocchio as pin

    return str(pin.__version__)


def _version() -> str:
    """The installed ismo's version (``ismo.__version__``, which this layer cannot import)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("ismo")
    except PackageNotFoundError:  # pragma: no cover - running from a bare source tree
        return "unknown"


@functools.cache
def _design_code() -> str:
    """Hash of the design's source (this package's modules) [hex SHA-256].

    In the key so that a change of the design rule, even one without a version bump (a
    source checkout), never reads a design made by the old rule.
    """
    h = hashlib.sha256()
    for path in sorted(Path(__file__).resolve().parent.glob("*.py")):
        h.update(path.name.encode("utf-8") + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def design_key(
    robot: Robot,
    *,
    dt: float,
    frames: tuple[str, ...],
    contact_force: float,
    samples: int,
    seed: int,
    quantization: float = 0.0,
    position_noise: float = 0.0,
    residual: tuple[float, ...] | None = None,
) -> str:
    """Hash of everything that determines the default design [hex SHA-256].

    That is the Pinocchio model as Pinocchio serialises it (joint types and placements,
    inertias, frames and their placements, gravity: what remains after locked joints,
    removed subtrees and payloads), the robot's joint limits (the sampled box and the
    velocity set), dt, the disturbance set (frames and force), the sampling (count and
    seed), :data:`DESIGN_FORMAT`, the ismo and Pinocchio versions and a hash of the
    design's source code (``ismo/design/*.py``). Friction is left out: it enters
    neither the bounds nor the design rule, so a model with other friction has the same
    gains.
    """
    limits = robot.joint_limits
    payload = {
        "design_format": DESIGN_FORMAT,
        "ismo": _version(),
        "design_code": _design_code(),
        "pinocchio": _pinocchio_version(),
        "dt": repr(float(dt)),
        "frames": list(frames),
        "contact_force": repr(float(contact_force)),
        "samples": int(samples),
        "seed": int(seed),
        "sensor": [repr(float(quantization)), repr(float(position_noise))],
        "residual": None if residual is None else [repr(float(x)) for x in residual],
        "joints": list(robot.joint_names),
        "limits": {
            k: [repr(float(x)) for x in getattr(limits, k)]
            for k in ("lower", "upper", "velocity", "effort")
        },
    }
    h = hashlib.sha256(json.dumps(payload, sort_keys=True).encode("utf-8"))
    h.update(b"\0")
    h.update(_model_text(robot).encode("utf-8"))
    return h.hexdigest()


def _rounded(x: float) -> float:
    """``x`` to :data:`DESIGN_DT_DIGITS` significant digits (logs alike share a design)."""
    return float(f"{float(x):.{DESIGN_DT_DIGITS}g}")


def default_design(
    robot: Robot,
    dt: float,
    *,
    quantization: float = 0.0,
    position_noise: float = 0.0,
    residual: tuple[float, ...] | None = None,
) -> DefaultDesign:
    """The default design of ``robot`` at sample period ``dt`` [s], not yet run.

    The design's dt is ``dt`` rounded to :data:`DESIGN_DT_DIGITS` significant digits.
    ``quantization`` and ``position_noise`` [rad] are the sensor's (estimated from a log
    by :func:`ismo.design.sensor.estimate_sensor`): they set the extraction delay.
    ``residual`` [N m], one bound per joint, is added to the disturbance set as a box
    (what a first pass over the log measured); the three are rounded like dt.

    Raises:
        InvalidParameterError: ``dt`` is not a positive finite number.
    """
    dt_f = float(dt)
    if not np.isfinite(dt_f) or dt_f <= 0.0:
        raise InvalidParameterError(
            f"dt must be a positive sample period [s], got {dt!r}.", name="dt", value=dt
        )
    dt_f = _rounded(dt_f)
    name = robot.source or str(robot.model.name)
    if is_paper_arm(robot):
        return DefaultDesign(name, dt_f, True, (), 0.0, 0, 0, "")
    frames = tool_frames(robot)
    samples, seed = int(DEFAULT_GAIN_SAMPLES), int(DEFAULT_GAIN_SEED)
    sensor = {
        "quantization": _rounded(quantization) if quantization > 0.0 else 0.0,
        "position_noise": _rounded(position_noise) if position_noise > 0.0 else 0.0,
        "residual": None if residual is None else tuple(_rounded(x) for x in residual),
    }
    key = design_key(
        robot,
        dt=dt_f,
        frames=frames,
        contact_force=DEFAULT_CONTACT_FORCE,
        samples=samples,
        seed=seed,
        **sensor,  # type: ignore[arg-type]
    )
    return DefaultDesign(
        name,
        dt_f,
        False,
        frames,
        DEFAULT_CONTACT_FORCE,
        samples,
        seed,
        key,
        **sensor,  # type: ignore[arg-type]
    )


def bounds_key(robot: Robot, design: DefaultDesign) -> str:
    """Hash of what the design's dynamics bounds depend on [hex SHA-256].

    The design key without dt, the disturbance set and the sensor: the model, its
    limits, the sampling, the design code and the versions. Logs of one robot share the
    bounds (the slow part of a design: about 5 s on a Panda) even where their residual
    boxes give each its own gains.
    """
    return design_key(
        robot, dt=0.0, frames=(), contact_force=0.0, samples=design.samples, seed=design.seed
    )


def run_default_design(
    robot: Robot, design: DefaultDesign, bounds: DynamicsBounds | None = None
) -> DesignReport:
    """Run ``design`` (not Table V) on ``robot``: :func:`~ismo.design.rule.design_report`.

    ``bounds``: the dynamics bounds of the design's sampling, if already computed.

    Raises:
        InvalidParameterError: ``design`` is Table V, which is not designed.
    """
    from ismo.design.rule import design_report

    if design.table_v:
        raise InvalidParameterError(
            "The paper arm's default gains are Table V (ISMOGains.paper()); there is "
            "nothing to design.",
            name="design",
            value=design,
        )
    return design_report(
        robot,
        dt=design.dt,
        disturbance_bound=list(design.sets()),
        samples=design.samples,
        seed=design.seed,
        quantization=design.quantization,
        position_noise=design.position_noise,
        bounds=bounds,
    )
