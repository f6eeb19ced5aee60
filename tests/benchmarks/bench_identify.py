"""Benchmark of issue 14: identification of the Panda from the Gaz et al. log, excite, MuJoCo.

Targets (issue 14), each printed beside its measured figure:

* validation RMS in the 5 Hz band, time split (first 70 % / last 30 %) and phase split
  (validate on 9.4–13.4 s): ≤ 0.12 N m mean and ≤ 0.2 N m on every joint, both splits;
* the identified model passes the Robot's inertia checks and survives a URDF round trip
  at 6 significant digits;
* ISMO free-motion residual on the validation part with the identified model, 30 ms
  extraction filter: ≤ 0.2 N m mean (0.45 with the hand-less URDF and no friction);
* parameters recovered from a noise-free MuJoCo run of an ``excite`` trajectory: base
  parameters within 1 %, friction within 2 %;
* condition number of an ``excite`` trajectory for the Panda, 20 s, as ``identify``
  reports it: below the Gaz trajectory's;
* ``identify`` on 20 s at 1 kHz: ≤ 30 s.

Data: the Gaz log is not committed (licence). Fetch it with::

    git clone https://github.com/marcocognetti/FrankaEmikaPandaDynModel
    # the folder matlab/data/Exciting_Traj/Trajectory_1/rbt_log

Run: ``python tests/benchmarks/bench_identify.py --data DIR/rbt_log``
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

import ismo
from ismo.identification.excite import ExcitationSettings, excite
from ismo.identification.identify import IdentificationSettings, condition_number
from ismo.identification.regressor import base_parameters, standard_parameters
from ismo.identification.urdf import write_urdf
from ismo.io.logs import Log

PHASE = (9.4, 13.4)


def _panda() -> ismo.Robot:
    return ismo.Robot.from_example_robot_data("panda").without_subtree("panda_hand")


def _gaz(folder: Path, robot: ismo.Robot, *, retime: bool = True) -> Log:
    """The Gaz log on a uniform grid; ``retime``: timestamps rebuilt from Δq and the velocity.

    The log's own timestamps jitter by 0.7–1.6 ms around the robot's 1 ms tick and it
    repeats 1131 samples; ``repair_timestamps="velocity"`` drops the repeats and counts
    the ticks of every interval from Δq / q̇ (docs/logs.md, "Timestamps").
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if not retime:
            return ismo.read_log(folder, robot, format="gaz", resample=True)
        return ismo.read_log(
            folder, robot, format="gaz", repair_timestamps="velocity", allow_gaps=True
        )


def _row(name: str, measured: str, target: str, ok: bool | None) -> None:
    met = "info" if ok is None else ("yes" if ok else "NO")
    print(f"| {name} | {measured} | {target} | {met} |")


#: τ of the extraction filter of the issue's ISMO residual target [s].
FILTER = 0.03


def _panda_gains(robot: ismo.Robot, dt: float) -> ismo.ISMOGains:
    """Gains designed for ``robot`` as docs/logs.md recommends for a robot other than the
    paper arm: a 20 N contact force at the flange (the shipped Panda design,
    examples/gains_panda.toml, puts it at the hand's TCP; this arm has no hand)."""
    return ismo.design_gains(robot, dt=dt, contact_force_bound=20.0, contact_frame="panda_link8")


def _ismo_residual(
    robot: ismo.Robot,
    log: Log,
    window: tuple[float, float],
    gains: ismo.ISMOGains,
    **options: object,
) -> np.ndarray:
    """Per-joint RMS of the ISMO's d̂_ext on ``window`` (free motion: all of it is error)."""
    obs = ismo.IntegralSlidingModeObserver(robot, gains, log.dt, **options)  # type: ignore[arg-type]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est = obs.estimate(log.q, log.tau).tau_ext
    m = (log.t >= window[0]) & (log.t <= window[1])
    return np.sqrt(np.mean(est[m] ** 2, axis=0))


def _ideal_residual(
    robot: ismo.Robot, log: Log, window: tuple[float, float], order: int
) -> np.ndarray:
    """τ − inverse dynamics on the *measured* velocity (q̈ from its 20 Hz zero-phase
    filtered derivative), through ``order`` causal first-order 30 ms stages: what the
    model allows an observer with the same extraction filter (1: (25); 2: critically
    damped) to reach."""
    import scipy.signal

    assert log.velocity is not None
    sos = scipy.signal.butter(4, 20.0, fs=1.0 / log.dt, output="sos")
    acc = np.gradient(scipy.signal.sosfiltfilt(sos, log.velocity, axis=0), log.dt, axis=0)
    tid = np.array(
        [robot.inverse_dynamics(q, v, a) for q, v, a in zip(log.q, log.velocity, acc, strict=True)]
    )
    r = log.tau - tid
    a_f = float(np.exp(-log.dt / FILTER))
    for _ in range(order):
        r = scipy.signal.lfilter([1.0 - a_f], [1.0, -a_f], r, axis=0)
    m = (log.t >= window[0]) & (log.t <= window[1])
    return np.sqrt(np.mean(r[m] ** 2, axis=0))


def _round_trip(robot: ismo.Robot) -> tuple[bool, float]:
    with tempfile.TemporaryDirectory() as d:
        path = write_urdf(robot, Path(d) / "identified.urdf", digits=6)
        back = ismo.Robot.from_urdf(path)  # inertia checks on
    rng = np.random.default_rng(0)
    lo, hi = robot.position_limits
    worst = 0.0
    for _ in range(20):
        q = rng.uniform(lo, hi)
        m0, m1 = robot.mass_matrix(q), back.mass_matrix(q)
        g0, g1 = robot.gravity(q), back.gravity(q)
        worst = max(
            worst,
            float(np.abs(m1 - m0).max() / np.abs(m0).max()),
            float(np.abs(g1 - g0).max() / max(np.abs(g0).max(), 1e-9)),
        )
    return True, worst


def _mujoco_recovery(traj: object, robot: ismo.Robot) -> tuple[float, float, float, float]:
    """Play ``traj`` on the MuJoCo plant (computed torque + PD), identify, compare.

    The plant's friction: MuJoCo's joint damping (viscous) and a Coulomb torque
    ``coulomb · tanh(q̇/0.02)`` subtracted from the logged torque before MuJoCo applies it
    (MuJoCo's own ``frictionloss`` is a constraint, not this model). The logged τ is the
    commanded torque, as a robot logs it.
    """
    viscous = np.array([0.6, 0.5, 0.4, 0.4, 0.2, 0.2, 0.1])
    coulomb = np.array([0.5, 0.4, 0.4, 0.3, 0.2, 0.2, 0.1])
    t_d, q_d, v_d, a_d = traj.t, traj.q, traj.velocity, traj.acceleration  # type: ignore[attr-defined]
    dt = 1e-3
    with tempfile.TemporaryDirectory() as d:
        urdf = write_urdf(robot, Path(d) / "plant.urdf", digits=17)
        plant = ismo.MujocoPlant(robot, timestep=1e-4, joint_damping=viscous, urdf=urdf)
        kp, kd = 400.0, 40.0

        commanded: list[np.ndarray] = []

        def controller(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
            k = min(int(round(t / dt)), t_d.size - 1)
            acc = a_d[k] + kp * (q_d[k] - q) + kd * (v_d[k] - v)
            tau = robot.inverse_dynamics(q, v, acc) + viscous * v + coulomb * np.tanh(v / 0.02)
            commanded.append(tau)
            return tau - coulomb * np.tanh(v / 0.02)  # what reaches the joint after Coulomb

        run = plant.simulate(controller, q0=q_d[0], v0=v_d[0], duration=float(t_d[-1]), dt=dt)
    log = Log(
        t=run.t, q=run.q, tau=np.array(commanded), joint_names=robot.joint_names,
        source="mujoco", dt=dt, velocity=run.velocity,
    )  # fmt: skip
    # Start from a wrong prior: every body's mass and inertia 20 % off.
    import pinocchio as pin

    model = pin.Model(robot.model)
    for j in range(1, model.njoints):
        i = model.inertias[j]
        model.inertias[j] = pin.Inertia(1.2 * i.mass, np.asarray(i.lever), 1.2 * i.inertia)
    prior = ismo.Robot(model, joint_limits=robot.joint_limits)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = ismo.identify(
            prior,
            log,
            validation=None,
            settings=IdentificationSettings(prior_weight=1.0, torque_hold=True),
        )
    base = res.base
    assert base is not None
    beta = base.of(standard_parameters(robot))
    beta_hat = np.array([p.value for p in res.parameters[: base.count]])
    big = np.abs(beta) >= 0.01 * np.abs(beta).max()
    rel_big = float(np.max(np.abs(beta_hat - beta)[big] / np.abs(beta)[big]))
    rel_all = float(np.max(np.abs(beta_hat - beta)) / np.abs(beta).max())
    f_visc = float(np.max(np.abs(res.friction.viscous - viscous) / viscous))
    f_coul = float(np.max(np.abs(res.friction.coulomb - coulomb) / coulomb))
    return rel_big, rel_all, f_visc, f_coul


SWEEP = (1e1, 1e3, 1e4, 1e5, 3e5, 1e6)


def _sweep(robot: ismo.Robot, log: Log) -> None:
    """The table of docs/identify.md: validation RMS mean / worst joint at each λ."""
    default = IdentificationSettings().prior_weight

    def cell(validation: object, **kw: object) -> str:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            rv = ismo.identify(robot, log, validation=validation, **kw).rms_validation
        assert rv is not None
        return f"{rv.mean():.3f} / {rv.max():.3f}"

    print("| λ | time split [N m] | phase split [N m] |")
    print("|---|---|---|")
    for lam in SWEEP:
        s = IdentificationSettings(prior_weight=lam)
        name = f"{lam:g}" + (" (default)" if lam == default else "")
        print(f"| {name} | {cell('time', settings=s)} | {cell(PHASE, settings=s)} |")
    print(f"| inertial=False | {cell('time', inertial=False)} | {cell(PHASE, inertial=False)} |")


def main() -> int:
    """Measure and print each figure beside its target."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True, help="the Gaz rbt_log folder")
    parser.add_argument("--skip-mujoco", action="store_true", help="skip the MuJoCo check")
    parser.add_argument(
        "--sweep",
        action="store_true",
        help="only print the prior-weight table of docs/identify.md (identify at each λ)",
    )
    args = parser.parse_args()
    if not (args.data / "exciting_traj_time.txt").is_file():
        print(
            f"{args.data} has no exciting_traj_time.txt. Fetch the Gaz et al. log:\n"
            "  git clone https://github.com/marcocognetti/FrankaEmikaPandaDynModel\n"
            "and pass --data .../matlab/data/Exciting_Traj/Trajectory_1/rbt_log",
            file=sys.stderr,
        )
        return 2
    robot = _panda()
    log = _gaz(args.data, robot)
    print(f"log: {len(log)} samples, dt = {log.dt:.4g} s, {log.duration:.2f} s")
    if args.sweep:
        _sweep(robot, log)
        return 0
    print("| metric | measured | target | met |")
    print("|---|---|---|---|")
    results = {}
    for label, validation in (("time split", "time"), ("phase split", PHASE)):
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = ismo.identify(robot, log, validation=validation)
        elapsed = time.perf_counter() - t0
        results[label] = res
        rv = res.rms_validation
        assert rv is not None
        _row(
            f"validation RMS 5 Hz band, {label} (per joint)",
            ", ".join(f"{x:.3f}" for x in rv) + f" N m; mean {rv.mean():.4f}, worst {rv.max():.3f}",
            "≤ 0.12 mean, ≤ 0.2 every joint",
            bool(rv.mean() <= 0.12 and rv.max() <= 0.2),
        )
        _row(f"identify wall time, {label} (20.5 s at 1 kHz)", f"{elapsed:.1f} s", "≤ 30 s",
             elapsed <= 30.0)  # fmt: skip
    res = results["time split"]
    print(f"| condition number, Gaz log | {res.condition_number:.2f} | — | info |")
    ok, worst = _round_trip(res.robot)
    _row("identified model: inertia checks + URDF round trip at 6 digits",
         f"passes; max relative change of M(q), G(q) {worst:.2e}", "passes", ok)  # fmt: skip
    window = res.split.validation
    assert window is not None
    gains = _panda_gains(res.robot, log.dt)
    _row("ISMO gains: design_gains(identified model, 20 N at panda_link8)", str(gains), "—", None)
    per = ", ".join
    r_id = _ismo_residual(res.robot, log, window, gains, filter_time_constant=FILTER)
    _row("ISMO free-motion residual on the validation part, identified model, designed "
         "gains, default (critically damped) extraction filter τ = 30 ms",
         per(f"{x:.3f}" for x in r_id) + f" N m; mean {r_id.mean():.4f}", "≤ 0.2 mean",
         bool(r_id.mean() <= 0.2))  # fmt: skip
    r_ideal = _ideal_residual(res.robot, log, window, order=2)
    _row("same filter, ideal (inverse dynamics on the measured velocity)",
         per(f"{x:.3f}" for x in r_ideal) + f" N m; mean {r_ideal.mean():.4f}", "—",
         None)  # fmt: skip
    for label, g, opts in (
        ("first-order (25) τ = 30 ms", gains,
         {"filter_time_constant": FILTER, "extraction_filter": "first_order"}),
        ("delay = 30 ms (docs' sensor path)", gains, {"delay": FILTER}),
        ("ISMOGains.paper() (Table V), critically damped τ = 30 ms", ismo.ISMOGains.paper(),
         {"filter_time_constant": FILTER}),
    ):  # fmt: skip
        r = _ismo_residual(res.robot, log, window, g, **opts)
        _row(f"same, {label}", per(f"{x:.3f}" for x in r) + f" N m; mean {r.mean():.4f}",
             "—", None)  # fmt: skip
    r_ideal1 = _ideal_residual(res.robot, log, window, order=1)
    _row("first-order (25) τ = 30 ms, ideal", f"mean {r_ideal1.mean():.4f} N m", "—", None)
    old = _gaz(args.data, robot, retime=False)
    r_old = _ismo_residual(res.robot, old, window, gains, filter_time_constant=FILTER)
    _row("same as the target row, log on its own (jittered) timestamps, resampled",
         f"mean {r_old.mean():.4f} N m", "—", None)  # fmt: skip
    r_urdf = _ismo_residual(robot, log, window, _panda_gains(robot, log.dt),
                            filter_time_constant=FILTER)  # fmt: skip
    _row("same as the target row, hand-less URDF without friction",
         f"mean {r_urdf.mean():.4f} N m", "0.45 (issue)", None)  # fmt: skip

    t0 = time.perf_counter()
    traj = excite(robot, settings=ExcitationSettings(duration=20.0, period=10.0))
    t_exc = time.perf_counter() - t0
    # The condition number as identify reports it, on the trajectory sampled at 1 kHz.
    ex_log = Log(
        t=traj.t, q=traj.q, tau=np.zeros_like(traj.q), joint_names=robot.joint_names,
        source="excite", dt=float(traj.t[1] - traj.t[0]), velocity=traj.velocity,
    )  # fmt: skip
    from ismo.identification.identify import prepare_data
    from ismo.identification.regressor import friction_regressor, joint_torque_regressor

    data, _ = prepare_data(ex_log)
    base = base_parameters(robot)
    y = joint_torque_regressor(robot, data.q, data.velocity, data.acceleration)
    cols = np.concatenate(
        [y[:, :, base.independent], friction_regressor(data.velocity, 0.02, sign=data.sign)],
        axis=2,
    )
    c_ex = condition_number(cols)
    _row("condition number, excite Panda 20 s (as identify reports it)",
         f"{c_ex:.2f} (design {t_exc:.0f} s)", f"< Gaz log's {res.condition_number:.2f}",
         bool(c_ex < res.condition_number))  # fmt: skip
    if not args.skip_mujoco:
        rel_big, rel_all, f_v, f_c = _mujoco_recovery(traj, robot)
        _row("MuJoCo recovery: base parameters ≥ 1 % of the largest, max relative error",
             f"{rel_big:.2%}", "≤ 1 %", rel_big <= 0.01)  # fmt: skip
        _row("MuJoCo recovery: every base parameter, max error / largest parameter",
             f"{rel_all:.2%}", "≤ 1 %", rel_all <= 0.01)  # fmt: skip
        _row("MuJoCo recovery: friction (viscous, Coulomb) max relative error",
             f"{f_v:.2%}, {f_c:.2%}", "≤ 2 %", max(f_v, f_c) <= 0.02)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
