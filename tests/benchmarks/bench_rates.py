"""The observer at the rates real arms log (issue 22): every target, printed beside its figure.

1. UR10e (``--data DIR``, the folder ``dataset_ur10e/`` of shamilmamedov/dynamic_calibration
   and its ``UR10E_parameters.txt`` and ``URe/urdf/ur10e.urdf``): every CSV written in the
   plain layout (t, q_, tau_ = K·i, v_) to a temporary folder, ``ismo estimate`` at its
   defaults with the CAD URDF and with a model identified by ``ismo identify`` on the
   authors' estimation run (rigid bodies, rotor inertia and friction, ``--model-out``):
   exit 0, no divergence, ≥ 95 % of the samples valid after the
   start-up (RECOVERING samples of the start-up window are not counted).
2. UR10e validation run (samples 700–4200), identified model: free-motion residual RMS
   per joint, the ISMO at its default against the momentum observer differentiating q at
   the same delay; and both given the log's velocity.
3. UR10e pushes (``collision/ur-20_01_22-push_pose_{1,2}``, 10 pushes): thresholds from the
   validation run (``ContactDetector.from_contact_free_run``), pushes found, false alarms
   on the validation run, detection time against the momentum observer's.
4. Panda MuJoCo pushes of issue 7 (paper encoder), library defaults: torque and force
   RMS, delay to half of each push (``bench_admittance.py``'s runs).
5. Paper arm, Section IV, Table V, defaults: settling and torque RMS.
6. Simulation, Panda and example-robot-data ``ur10``, 17-bit encoders, a smooth 10 N
   pulse at the tool, at 100, 125, 250, 500 Hz and 1 kHz: ``ismo estimate`` at its defaults
   on the written log: worst-joint RMS, the estimated resolution, valid samples beyond the
   design set.

Usage:
    python tests/benchmarks/bench_rates.py [--data DIR] [--only sim,ur10e,...]

Without ``--data`` the UR10e targets are skipped (said so); CI does not need the data.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import math
import re
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

import ismo
from ismo.cli import main as cli_main
from ismo.io.logs import read_estimates, write_log
from ismo.sim.scenarios import PANDA_Q_HOME, computed_torque_pd
from ismo.sim.sensors import EncoderQuantization, measure
from ismo.sim.simulation import simulate

ROWS: list[str] = []
RATES = (100.0, 125.0, 250.0, 500.0, 1000.0)
FINGERS = ("panda_finger_joint1", "panda_finger_joint2")


def row(metric: str, value: str, target: str, ok: bool | None) -> None:
    """Print and keep one table row; ``ok=None`` marks an information row."""
    met = "info" if ok is None else ("yes" if ok else "**NO**")
    line = f"| {metric} | {value} | {target} | {met} |"
    ROWS.append(line)
    print(line, flush=True)


def run_cli(argv: list[str]) -> tuple[int, str]:
    """``ismo ...`` in this process; (exit status, stdout + stderr)."""
    buf = io.StringIO()
    with (
        contextlib.redirect_stdout(buf),
        contextlib.redirect_stderr(buf),
        warnings.catch_warnings(),
    ):
        warnings.simplefilter("ignore")
        try:
            rc = cli_main(argv)
        except SystemExit as exc:  # argparse
            rc = int(exc.code or 0)
    return rc, buf.getvalue()


# -- 6. simulation at five rates --------------------------------------------------------
def _sim_robot(name: str) -> tuple[ismo.Robot, np.ndarray, str]:
    if name == "panda":
        robot = ismo.Robot.from_example_robot_data("panda", locked_joints=FINGERS)
        return robot, PANDA_Q_HOME.copy(), "panda_link8"
    robot = ismo.Robot.from_example_robot_data("ur10")
    return robot, np.array([0.0, -1.2, 1.5, -1.8, -1.57, 0.0]), "tool0"


def simulated_run(name: str, rate: float, folder: Path) -> tuple[Path, np.ndarray]:
    """A 6 s run at ``rate`` [Hz], 17-bit encoders, a smooth 10 N pulse at the tool (2–3 s).

    The arm tracks a slow sine about its start pose (so that the encoders dither) with a
    PD on the exact model; the pulse is sin² over 1 s along the world's −z and +x. Returns
    the log and the true external torque.
    """
    robot, q0, frame = _sim_robot(name)
    nv = robot.nv
    dt = 1.0 / rate
    amp = 0.2 * np.ones(nv)

    def ref(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        w = 2.0 * math.pi * 0.25
        return q0 + amp * np.sin(w * t), amp * w * np.cos(w * t), -amp * w * w * np.sin(w * t)

    ctrl = computed_torque_pd(robot, ref, 100.0, 20.0)
    fid = int(robot.model.getFrameId(frame))
    dyn = robot.dynamics()
    force = 10.0 * np.array([1.0, 0.0, -1.0]) / math.sqrt(2.0)

    def d_ext(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        s = t - 2.0
        if not 0.0 <= s <= 1.0:
            return np.zeros(nv)
        jac = dyn.frame_jacobian(q, fid, reference="world")[:3]
        return (math.sin(math.pi * s) ** 2) * (jac.T @ force)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run = simulate(
            robot,
            ctrl,
            q0=q0,
            v0=ref(0.0)[1],
            duration=6.0,
            dt=dt,
            disturbance=d_ext,
            substeps=max(2, int(round(2e-3 / (dt / 10.0)))) if rate < 500 else 2,
        )
    counts = EncoderQuantization(counts_per_revolution=2.0**17, gear_ratio=1.0)
    q = measure(run.q, counts)
    log = folder / f"{name}_{int(rate)}hz.csv"
    write_log(log, run.t, q, run.tau, robot.joint_names)
    return log, run.tau_ext


def simulation_targets() -> None:
    """Target 6: ``ismo estimate`` at its defaults on simulated logs at five rates."""
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for name in ("panda", "ur10"):
            for rate in RATES:
                t0 = time.perf_counter()
                log, truth = simulated_run(name, rate, folder)
                out = folder / f"{log.stem}_est.csv"
                robot_args = (
                    ["--robot", "panda", "--locked-joint", *FINGERS]
                    if name == "panda"
                    else ["--robot", "ur10"]
                )
                rc, text = run_cli(["estimate", *robot_args, "--log", str(log), "--out", str(out)])
                if rc != 0:
                    row(
                        f"{name} {rate:g} Hz: ismo estimate",
                        f"exit {rc}: {text[-200:]}",
                        "exit 0",
                        False,
                    )
                    continue
                res = read_estimates(out)
                peak = np.abs(truth).max(axis=0)
                loaded = peak >= 0.1 * peak.max()
                m = res.t >= 0.5
                err = np.sqrt(np.mean((res.tau_ext[m] - truth[m]) ** 2, axis=0))
                worst = float((err[loaded] / peak[loaded]).max())
                found = re.search(r"position resolution ([0-9.e+-]+) rad", text)
                delay = re.search(r"bandwidth: delay ([0-9.e+-]+) ms", text)
                gains_line = next((x for x in text.splitlines() if x.startswith("gains:")), "")
                bound = _torque_bound_of(gains_line)
                beyond = 0
                if bound is not None:
                    beyond = int((res.valid & (np.abs(res.tau_ext) > bound).any(axis=1)).sum())
                row(
                    f"{name} {rate:g} Hz, 17-bit: worst loaded joint RMS (delay "
                    f"{delay.group(1) if delay else '?'} ms, resolution "
                    f"{found.group(1) if found else '?'} rad printed; valid "
                    f"{100 * res.valid.mean():.1f} %; {time.perf_counter() - t0:.0f} s)",
                    f"{100 * worst:.1f} %",
                    "≤ 8 %",
                    worst <= 0.08 and found is not None,
                )
                row(
                    f"{name} {rate:g} Hz: valid samples beyond the design set",
                    str(beyond),
                    "0",
                    beyond == 0,
                )


def _torque_bound_of(gains_line: str) -> np.ndarray | None:
    """The design's torque bound, from the cache file the gains line names."""
    found = re.search(r"cached in (\S+\.toml)", gains_line)
    if not found:
        return None
    from ismo.io.config import load_gains

    g = load_gains(found.group(1))
    return None if g.torque_bound is None else np.asarray(g.torque_bound)


# -- 4. the Panda's MuJoCo pushes of issue 7 -----------------------------------------------
def panda_pushes(ticks: tuple[float, ...] = ()) -> None:
    """Target 4: bench_contact.py's push run, paper encoder, the library's default gains.

    Force: RMS of ‖F̂‖ − ‖F‖ from 50 ms after each push start over ‖F‖ (bench_contact's
    figure); torque: RMS of ‖d̂_ext − d_ext‖ over the same window over the RMS of ‖d_ext‖;
    delay: until F̂ reaches half the push. Worst push of 8. ``ticks``: also the design at
    these minimum delays in sample periods (information rows).
    """
    import bench_contact as bc

    from ismo.design import rule
    from ismo.sim.mujoco_plant import MujocoPlant

    robot = ismo.Robot.from_example_robot_data("panda", locked_joints=FINGERS)
    plant = MujocoPlant(robot, timestep=1e-4, joint_damping=0.05, friction_loss=0.1)
    pushes_ = bc.make_pushes(np.random.default_rng(0), 8)
    q0, v0 = bc.reference(0.0)[:2]
    end = pushes_[-1].start + pushes_[-1].duration + 0.5
    run = plant.simulate(bc.controller(robot), q0=q0, v0=v0, duration=end, dt=bc.DT, pushes=pushes_)
    q = bc.SENSORS["paper encoder 8000x100"].apply(run.q_true)
    truth = run.tau_ext_true
    cases = [("library defaults", rule.DELAY_TICKS)] + [(f"{t:g} ticks (info)", t) for t in ticks]
    for label, t in cases:
        old = rule.DELAY_TICKS
        rule.DELAY_TICKS = t
        try:
            gains = ismo.design_gains(
                robot, contact_force_bound=30.0, contact_frame=bc.FRAME, dt=bc.DT
            )
        finally:
            rule.DELAY_TICKS = old
        res = ismo.IntegralSlidingModeObserver(robot, gains, bc.DT).estimate(q, run.tau)
        figs = bc.push_figures(run.t, bc.force_of(robot, q, res.tau_ext), pushes_)
        torque = []
        for p in pushes_:
            win = (run.t >= p.start + 0.05) & (run.t < p.start + p.duration)
            err = np.linalg.norm(res.tau_ext[win] - truth[win], axis=1)
            torque.append(math.sqrt(np.mean(err**2) / np.mean(np.sum(truth[win] ** 2, axis=1))))
        wt, wf, wd = max(torque), float(figs["rms"].max()), float(figs["delay"].max())
        info = label != "library defaults"
        row(
            f"Panda MuJoCo pushes, paper encoder, {label} (delay {1e3 * (gains.delay or 0):.1f} "
            "ms): worst-push torque / force RMS, delay to half",
            f"{100 * wt:.1f} % / {100 * wf:.1f} % / {1e3 * wd:.1f} ms",
            "≤ 5 % / ≤ 5 % / ≤ 8 ms",
            None if info else (wt <= 0.05 and wf <= 0.05 and wd <= 0.008),
        )


# -- 5. the paper arm --------------------------------------------------------------------
def paper_arm() -> None:
    """Target 5: Section IV with the default gains of the paper arm (Table V) and settings."""
    from ismo.io.gain_cache import default_gains
    from ismo.metrics import rms_error, settling_time
    from ismo.sim.scenarios import paper_scenario

    robot = ismo.Robot.paper_arm()
    run = paper_scenario("sin", dt=1e-3).run(substeps=10)
    gains = default_gains(robot, 1e-3, cache=False).gains
    obs = ismo.IntegralSlidingModeObserver(robot, gains, 1e-3)
    res = obs.estimate(run.q, run.tau, q0_hat=np.zeros(3), v0_hat=np.zeros(3))
    ts = settling_time(res.t, res.tau_ext, run.tau_ext)
    rms = rms_error(res.t, res.tau_ext, run.tau_ext, start=0.1)
    which = "Table V" if gains == ismo.ISMOGains.paper() else str(gains)
    row(
        f"Paper arm, Section IV, default gains ({which}), default settings "
        f"(τ = {1e3 * obs.filter_time_constant:g} ms): settling, worst RMS",
        f"{ts:.4f} s, {100 * float(rms.max()):.2f} %",
        "≤ 0.0625 s, ≤ 0.3 %",
        ts <= 0.0625 and float(rms.max()) <= 3e-3,
    )


# -- 1–3. the UR10e logs ----------------------------------------------------------------
#: The authors' split (main.m, 1-based inclusive sample ranges).
ESTIMATION = ("identification_data/ur-20_02_10-30sec_12harm.csv", 635, 3510)
VALIDATION = ("validation_data/ur-20_01_17-ptp_10_points.csv", 700, 4200)
PUSHES = ("collision/ur-20_01_22-push_pose_1.csv", "collision/ur-20_01_22-push_pose_2.csv")


def drive_gains(data: Path) -> np.ndarray:
    """K [N m/A] per joint: ``drvGains`` of ``UR10E_parameters.txt``."""
    text = (data / "UR10E_parameters.txt").read_text(encoding="utf-8")
    found = re.search(r"drvGains\s*=\s*\[([^\]]*)\]", text)
    if not found:
        raise SystemExit(f"{data / 'UR10E_parameters.txt'}: no drvGains")
    return np.array([float(x) for x in found.group(1).split()])


def ur_plain(src: Path, dst: Path, names: tuple[str, ...], k: np.ndarray, rows=None) -> int:
    """Write a UR log (parseURData.m: t, q, q̇, i, i_des, τ_des) as t, q_, tau_ = K·i, v_.

    The first 19 columns are used (two early logs have only t, q, q̇, i). Rows with
    another field count than the first row's (a logger cut mid-row) are dropped; ``rows``
    (1-based, inclusive) keeps a segment. Returns the number of rows written.
    """
    lines = src.read_text(encoding="utf-8").splitlines()
    fields = lines[0].count(",")
    good = [ln for ln in lines if ln.count(",") == fields]
    a = np.array([[float(x) for x in ln.split(",")] for ln in good])
    if rows is not None:
        a = a[rows[0] - 1 : rows[1]]
    t = a[:, 0] - a[0, 0]
    out = np.column_stack([t, a[:, 1:7], a[:, 13:19] * k, a[:, 7:13]])
    header = ["t", *(f"q_{n}" for n in names), *(f"tau_{n}" for n in names)]
    header += [f"v_{n}" for n in names]
    np.savetxt(dst, out, delimiter=",", header=",".join(header), comments="", fmt="%.6f")
    return int(a.shape[0])


def _after_startup(res: ismo.ObserverResult) -> float:
    """Share of valid samples, the start-up window's RECOVERING samples not counted."""
    rec = (res.faults & int(ismo.Fault.RECOVERING)) != 0
    first = int(np.argmin(rec)) if not rec.all() else len(rec)
    return float(res.valid[first:].mean()) if first < len(rec) else 0.0


def ur10e_targets(data: Path) -> None:
    """Targets 1–3 on the UR10e logs."""
    base = data / "dataset_ur10e"
    urdf = data / "URe" / "urdf" / "ur10e.urdf"
    robot = ismo.Robot.from_urdf(urdf)
    names = tuple(robot.joint_names)
    k = drive_gains(data)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        est = folder / "estimation.csv"
        ur_plain(base / ESTIMATION[0], est, names, k, rows=ESTIMATION[1:])
        t0 = time.perf_counter()
        rc, text = run_cli([
            "identify", "--urdf", str(urdf), "--log", str(est), "--validation", "none",
            "--out", str(folder / "ident.urdf"), "--model-out", str(folder / "model.toml"),
        ])  # fmt: skip
        row(
            "UR10e: ismo identify on the estimation run",
            f"exit {rc} ({time.perf_counter() - t0:.0f} s)",
            "exit 0",
            rc == 0,
        )
        # The identified model: rigid bodies, rotor inertia and friction (issue 23).
        identified = [
            "--urdf",
            str(folder / "ident.urdf"),
            "--model-file",
            str(folder / "model.toml"),
        ]
        models = {"CAD URDF": ["--urdf", str(urdf)], "identified": identified}
        logs = sorted(base.glob("*/*.csv"))
        plain = {}
        for src in logs:
            dst = folder / f"{src.parent.name}__{src.name}"
            ur_plain(src, dst, names, k)
            plain[src.relative_to(base).as_posix()] = dst
        for label, model in models.items():
            worst, fails, shares = 1.0, [], []
            for key, dst in plain.items():
                out = folder / f"est_{label[:3]}_{dst.name}"
                rc, text = run_cli(["estimate", *model, "--log", str(dst), "--out", str(out)])
                if rc != 0:
                    fails.append(f"{key}: {text.strip().splitlines()[-1][:120]}")
                    continue
                share = _after_startup(read_estimates(out))
                shares.append(share)
                worst = min(worst, share)
            row(
                f"UR10e, {label}: ismo estimate at its defaults on all {len(plain)} CSVs "
                f"(valid after start-up: worst {100 * worst:.1f} %, median "
                f"{100 * float(np.median(shares)) if shares else 0:.1f} %)",
                f"{len(plain) - len(fails)} of {len(plain)} exit 0; worst {100 * worst:.1f} %"
                + (f"; failed: {'; '.join(fails[:3])}" if fails else ""),
                "exit 0, ≥ 95 % valid",
                not fails and worst >= 0.95,
            )
        ident = models["identified"]
        validation(folder, plain, ident, names)


def _run(folder: Path, model: list[str], log: Path, extra: list[str], tag: str):
    out = folder / f"{tag}.csv"
    rc, text = run_cli(["estimate", *model, "--log", str(log), "--out", str(out), *extra])
    if rc != 0:
        raise SystemExit(f"estimate {tag} failed: {text[-400:]}")
    delay = re.search(r"bandwidth: delay ([0-9.e+-]+) ms", text)
    return read_estimates(out), (float(delay.group(1)) * 1e-3 if delay else None)


def validation(folder: Path, plain: dict[str, Path], model: list[str], names) -> None:
    """Targets 2 and 3: free-motion residual and pushes, ISMO against the momentum observer."""
    val = plain[VALIDATION[0]]
    lo, hi = VALIDATION[1] - 1, VALIDATION[2]
    ismo_d, delay = _run(folder, model, val, [], "val_ismo")
    assert delay is not None
    d = ["--delay", f"{delay:.6g}"]
    mo_d, _ = _run(folder, model, val, ["--observer", "momentum", *d], "val_mo")
    ismo_v, _ = _run(folder, model, val, ["--use-log-velocity"], "val_ismo_v")
    mo_v, _ = _run(
        folder, model, val, ["--observer", "momentum", "--use-log-velocity", *d], "val_mo_v"
    )

    def rms(res: ismo.ObserverResult) -> np.ndarray:
        return np.sqrt(np.mean(res.tau_ext[lo:hi] ** 2, axis=0))

    a, b, c, e = rms(ismo_d), rms(mo_d), rms(ismo_v), rms(mo_v)
    fmt = lambda x: " ".join(f"{v:.2f}" for v in x)  # noqa: E731
    row(
        f"UR10e validation 700–4200, residual RMS [N m], delay {1e3 * delay:.1f} ms: "
        "ISMO default vs momentum differentiating q",
        f"{fmt(a)} vs {fmt(b)}",
        "ISMO ≤ momentum on every joint",
        bool(np.all(a <= b)),
    )
    row(
        "UR10e validation, both given the log's velocity: ISMO vs 1.2 × momentum",
        f"{fmt(c)} vs {fmt(1.2 * e)}",
        "ISMO ≤ 1.2 × momentum on every joint",
        bool(np.all(c <= 1.2 * e)),
    )
    mo = ["--observer", "momentum"]
    pushes(
        folder,
        plain,
        model,
        {"ismo": (ismo_d, []), "momentum": (mo_d, [*mo, *d])},
        {
            "ismo": (ismo_v, ["--use-log-velocity"]),
            "momentum": (mo_v, [*mo, "--use-log-velocity", *d]),
        },
    )


def _push_windows(res: ismo.ObserverResult) -> list[tuple[float, float]]:
    """The pushes of a push log, from the reference (momentum observer, log velocity).

    The arm rests; a push is where ‖r‖ exceeds 10 N m (a quarter of the weakest push
    the issue names, 25 N m), merged across dips shorter than 0.3 s, at least 0.1 s long.
    """
    on = np.linalg.norm(res.tau_ext, axis=1) > 10.0
    t = res.t
    edges = np.diff(on.astype(int), prepend=0, append=0)
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    out: list[list[float]] = []
    for s, e in zip(starts, ends, strict=True):
        a, b = float(t[s]), float(t[min(e, len(t) - 1)])
        if out and a - out[-1][1] < 0.3:
            out[-1][1] = b
        else:
            out.append([a, b])
    return [(a, b) for a, b in out if b - a >= 0.1]


def pushes(
    folder: Path, plain: dict[str, Path], model: list[str], diffed: dict, measured: dict
) -> None:
    """Target 3: pushes detected with thresholds from the validation run."""
    windows: dict[str, list[tuple[float, float]]] = {}
    for key in PUSHES:
        ref, _ = _run(
            folder,
            model,
            plain[key],
            ["--observer", "momentum", "--use-log-velocity"],
            f"r{key[-5]}",
        )
        windows[key] = _push_windows(ref)
    total = sum(len(w) for w in windows.values())
    for info, runs in (("differentiated q", diffed), ("the log's velocity", measured)):
        delays: dict[str, list[float]] = {}
        false: dict[str, int] = {}
        for name, (val_res, extra) in runs.items():
            dt = float(np.median(np.diff(val_res.t)))
            det = ismo.ContactDetector.from_contact_free_run(
                val_res.tau_ext[val_res.valid], dt, k=5.0
            )
            false[name] = len(det.detect(val_res.t, val_res.tau_ext, valid=val_res.valid).intervals)
            delays[name] = []
            for key in PUSHES:
                res, _ = _run(folder, model, plain[key], extra, f"p_{name}_{info[:3]}_{key[-5]}")
                got = det.detect(res.t, res.tau_ext, valid=res.valid)
                for a, b in windows[key]:
                    starts = [s for (s, _e) in got.intervals if a - 0.2 <= s <= b]
                    if starts:
                        delays[name].append(min(starts) - a)
        i, m = delays["ismo"], delays["momentum"]
        row(
            f"UR10e pushes ({info}), thresholds from the validation run (k = 5): found",
            f"ISMO {len(i)}/{total}, momentum {len(m)}/{total}",
            "10/10",
            len(i) == total == 10,
        )
        row(
            f"UR10e validation run ({info}): false alarms",
            f"ISMO {false['ismo']}, momentum {false['momentum']}",
            "0",
            false["ismo"] == 0,
        )
        if i and m:
            mi, mm = 1e3 * float(np.median(i)), 1e3 * float(np.median(m))
            row(
                f"UR10e pushes ({info}): median detection after the reference onset",
                f"ISMO {mi:.0f} ms, momentum {mm:.0f} ms",
                "ISMO ≤ momentum + 10 ms",
                mi <= mm + 10.0,
            )


def main() -> int:
    """Run the benchmark; print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=None, help="the dynamic_calibration folder")
    parser.add_argument("--only", default="", help="comma-separated: ur10e, sim, panda, paper")
    args = parser.parse_args()
    only = {x for x in args.only.split(",") if x}
    print("| metric | figure | target | met |\n|---|---|---|---|")
    if not only or "ur10e" in only:
        if args.data is None:
            print("| UR10e targets | skipped: no --data | — | info |")
        else:
            ur10e_targets(args.data)
    if not only or "sim" in only:
        simulation_targets()
    if not only or "paper" in only:
        paper_arm()
    if not only or "panda" in only:
        panda_pushes(ticks=(5.0,) if "ticks" in only else ())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
