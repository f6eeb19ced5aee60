"""Plausibility checks of a robot model and of joint positions.

Model checks (see docs/reliability.md): a model is refused with
:class:`~ismo.errors.InertiaError` when a link has negative mass, zero mass but rotational
inertia, an inertia tensor that is not positive semi-definite or that breaks the triangle
inequality I_a + I_b ≥ I_c of its principal moments, when a moving joint moves no mass, or
when M(q) (Property 1) is not positive definite at the neutral and a few seeded
configurations (:func:`check_model_inertia`, run by :class:`~ismo.Robot` with
``check_inertia=True``). Point masses and thin rods (zero principal moments) are accepted:
they are idealisations URDFs use, and the M(q) check catches them where they make M
singular.

Position checks: :func:`check_positions_plausible` refuses joint positions far outside the
joint limits and names the likely unit mix-up (degrees, millimetres).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from ismo._types import FloatArray
from ismo._validation import _to_float_array, as_samples
from ismo.errors import ImplausibleInputError, InertiaError
from ismo.model.dynamics import Dynamics

if TYPE_CHECKING:
    from ismo.model.robot import Robot

__all__ = [
    "check_body",
    "check_model_inertia",
    "check_positions_plausible",
    "check_samples_plausible",
]


#: Relative tolerance of the inertia checks (URDF values are printed rounded).
INERTIA_RTOL = 1e-6
#: M(q) counts as singular when λ_min(M) ≤ this times λ_max(M).
MASS_MATRIX_RCOND = 1e-10
#: Seeded configurations (besides the neutral one) at which M(q) is checked.
MASS_MATRIX_SAMPLES = 4


def check_body(mass: float, tensor: FloatArray, where: str) -> None:
    """Refuse a mass [kg] and rotational inertia about the COM [kg m²] no body can have.

    Args:
        mass: the body's mass [kg].
        tensor: its rotational inertia about the centre of mass [kg m²], shape (3, 3).
        where: the body in words, for messages.

    Raises:
        InertiaError: negative mass, zero mass with inertia, a tensor that is not positive
            semi-definite, or principal moments breaking the triangle inequality.
    """
    fix = "Fix the URDF (or pass check_inertia=False to load it anyway)."
    if mass < 0.0:
        raise InertiaError(f"{where} has negative mass {mass!r} kg; masses must be >= 0. {fix}")
    scale = float(np.abs(tensor).max())
    if mass == 0.0:
        if scale > 0.0:
            raise InertiaError(
                f"{where} has zero mass but a non-zero inertia tensor; a massless link has "
                f"no rotational inertia. Give its mass [kg] or zero the inertia. {fix}"
            )
        return
    eig = np.linalg.eigvalsh(tensor)
    tol = INERTIA_RTOL * scale
    if eig[0] < -tol:
        raise InertiaError(
            f"{where} (mass {mass!r} kg) has an inertia tensor that is not positive "
            f"semi-definite: principal moments {eig.tolist()} kg m². {fix}"
        )
    if eig[0] + eig[1] < eig[2] - tol:
        raise InertiaError(
            f"{where} (mass {mass!r} kg) has principal moments {eig.tolist()} kg m² that break "
            f"the triangle inequality I1 + I2 >= I3 ({float(eig[0] + eig[1])!r} < "
            f"{float(eig[2])!r}); no "
            f"rigid body has them. {fix}"
        )


def _child_link(model: Any, jid: int) -> str:
    """Name of the body frame (URDF link) attached to joint ``jid``, else the joint name."""
    for frame in model.frames:
        if frame.parentJoint == jid and str(frame.type).endswith("BODY"):
            return str(frame.name)
    return str(model.names[jid])


def check_model_inertia(model: Any, source: str) -> None:
    """Refuse impossible body inertias, joints that move no mass, and a singular M(q).

    Args:
        model: the ``pinocchio.Model`` to check (only read).
        source: where the model came from, for messages.

    Raises:
        InertiaError: a body's mass or inertia is impossible, a moving joint moves no
            mass, or M(q) is not positive definite at the neutral or a seeded sample.
    """
    for jid in range(1, model.njoints):
        inertia = model.inertias[jid]
        where = (
            f"{source}: the body of joint {model.names[jid]!r} (link {_child_link(model, jid)!r} "
            "and the links fixed to it)"
        )
        check_body(float(inertia.mass), np.asarray(inertia.inertia, dtype=float), where)
    for jid in range(1, model.njoints):
        subtree = list(model.subtrees[jid])
        if sum(float(model.inertias[i].mass) for i in subtree) <= 0.0:
            link = _child_link(model, jid)
            raise InertiaError(
                f"{source}: joint {model.names[jid]!r} moves link {link!r} and its children, "
                "which have no mass (no <inertial>, or zero mass); M(q) would be singular. "
                f"Add an <inertial> with a positive mass to {link!r}, or make the joint fixed."
            )
    # A workspace without configuration maps: it is fed Pinocchio configurations.
    dyn = Dynamics(model)
    lower = np.asarray(model.lowerPositionLimit, dtype=float)
    upper = np.asarray(model.upperPositionLimit, dtype=float)
    ok = np.isfinite(lower) & np.isfinite(upper) & (upper - lower < 1e3)
    lo = np.where(ok, lower, -math.pi)
    hi = np.where(ok, upper, math.pi)
    rng = np.random.default_rng(0)
    configs = [("neutral", np.asarray(pin.neutral(model), dtype=float))]
    for i in range(MASS_MATRIX_SAMPLES):
        q = pin.normalize(model, rng.uniform(lo, hi))  # (cos, sin) pairs of continuous joints
        configs.append((f"seeded sample {i}", np.asarray(q, dtype=float)))
    for label, q in configs:
        mass_matrix = dyn.mass_matrix(q)
        eig, vec = np.linalg.eigh(mass_matrix)
        if not (np.all(np.isfinite(eig)) and eig[0] > MASS_MATRIX_RCOND * max(eig[-1], 0.0)):
            j = int(np.argmax(np.abs(vec[:, 0])))
            name = next(
                model.names[k] for k in range(1, model.njoints) if model.joints[k].idx_v == j
            )
            raise InertiaError(
                f"{source}: M(q) is not positive definite at the {label} configuration "
                f"(eigenvalues {eig[0]!r} .. {eig[-1]!r}); the motion of joint {name!r} meets no "
                "inertia. Check that joint's <axis> and the <inertial> of the links it moves "
                "(a point mass on the joint axis has no inertia about it)."
            )


#: A position may exceed a joint limit by this fraction of the joint's range (encoder
#: offsets, soft limits, small overshoot) before it counts as implausible.
LIMIT_MARGIN = 0.25
#: Smallest margin beyond a limit [rad] for revolute, [m] for prismatic joints.
MIN_MARGIN_REVOLUTE = 0.2
MIN_MARGIN_PRISMATIC = 0.02
#: |q| beyond this [rad] is implausible for a revolute joint without limits (two turns).
UNBOUNDED_REVOLUTE_MAX = 4.0 * math.pi
#: The degrees (millimetres) hint needs a value beyond 2π rad (this many metres) [m].
UNIT_HINT_MIN_PRISMATIC = 1.0
_DEG = 180.0 / math.pi


def check_positions_plausible(robot: Robot, q: Any, *, name: str = "q") -> None:
    """Refuse joint positions far outside the joint limits, naming the likely unit mix-up.

    A position log in degrees (or millimetres) instead of radians (metres) is the most
    common unit mistake, and the observer cannot see it: it would estimate large, wrong
    torques without complaint. This check sees it whenever a value lies well outside the
    joint's limits: beyond ``LIMIT_MARGIN`` of the joint's range (at least 0.2 rad or 2 cm)
    past a limit, or, for a revolute joint without limits, beyond two turns (4π rad).
    Continuous joints are not checked (they may wind up). Values inside the limits pass,
    so small motions recorded in degrees are not detectable by any check of this kind.

    The observers run it on ``reset(q0)`` and on every sample of ``estimate`` (switch it
    off with ``FaultSettings(check_units=False)``), but not on each streaming ``update``:
    a stream must not stop on one sample, and a lone far-off sample is a spike that the
    spike rule rejects. The command line runs it on every log.

    Args:
        robot: the model whose joint limits apply.
        q: joint positions, shape (N, nv) or (nv,) [rad or m].
        name: argument or log name for the message.

    Raises:
        ImplausibleInputError: a value is far outside its joint's limits; the message names
            the joint, the sample and the value, and says whether the values would fit in
            the limits after a conversion from degrees (or millimetres): only when some
            value is beyond 2π rad (1 m), which no radian (metre) log reaches.
        ShapeError: ``q`` is not of shape (N, nv) or (nv,).
        NonFiniteError: ``q`` contains NaN or infinity.
    """
    nv = robot.nv
    arr = _to_float_array(name, q)
    if arr.ndim == 1 and arr.shape == (nv,):
        arr = arr.reshape(1, nv)
    check_samples_plausible(robot, as_samples(name, arr, nv), name=name)


def check_samples_plausible(robot: Robot, arr: FloatArray, *, name: str = "q") -> None:
    """:func:`check_positions_plausible` on an already validated (N, nv) array, no copy."""
    lower, upper = robot.position_limits
    model = robot.model
    kinds = {str(model.names[j]): model.joints[j].shortname() for j in range(1, model.njoints)}
    for j, joint in enumerate(robot.joint_names):
        if robot.continuous[j]:
            continue
        col = arr[:, j]
        prismatic = kinds.get(joint, "").startswith("JointModelP")  # PX, PY, PZ, Unaligned
        lo, hi = float(lower[j]), float(upper[j])
        if math.isfinite(lo) and math.isfinite(hi):
            min_margin = MIN_MARGIN_PRISMATIC if prismatic else MIN_MARGIN_REVOLUTE
            margin = max(LIMIT_MARGIN * (hi - lo), min_margin)
            bad = (col < lo - margin) | (col > hi + margin)
            allowed = f"its limits [{lo:.4g}, {hi:.4g}] {'m' if prismatic else 'rad'}"
        else:
            if prismatic:
                continue  # an unbounded prismatic joint has no plausible range
            bad = np.abs(col) > UNBOUNDED_REVOLUTE_MAX
            lo, hi, margin = -UNBOUNDED_REVOLUTE_MAX, UNBOUNDED_REVOLUTE_MAX, 0.0
            allowed = "two turns (4π rad) of a joint without limits"
        if not bad.any():
            continue
        k = int(np.flatnonzero(bad)[0])
        value = float(col[k])
        factor, unit, fix = (
            (1e3, "millimetres", "divide by 1000")
            if prismatic
            else (_DEG, "degrees", "convert with numpy.deg2rad")
        )
        scaled = col / factor
        # Only values no joint reaches in the SI unit look like the other unit: a joint a
        # little past its limit (talos at 0.79 rad against 0.52) or columns in the wrong
        # order also fit after dividing, but they are radians.
        beyond = float(np.max(np.abs(col))) > (
            UNIT_HINT_MIN_PRISMATIC if prismatic else 2 * math.pi
        )
        fits = beyond and bool(np.all((scaled >= lo - margin) & (scaled <= hi + margin)))
        hint = (
            f"The values fit the limits after dividing by {factor:.4g}: they look like "
            f"{unit}; {fix}."
            if fits
            else "Check the units, the joint order and the zero offset of the recording."
        )
        raise ImplausibleInputError(
            f"{name}: joint {joint!r} (column {j}) is {value!r} at sample {k}, far outside "
            f"{allowed}. {hint}",
            name=name,
            joint=joint,
            sample=k,
            value=value,
        )
