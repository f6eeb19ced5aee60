"""Contact localization on the Panda in MuJoCo (issue 25's Targets table).

Run: ``python tests/benchmarks/bench_localize.py [--contacts 500] [--pairs 100]``
(needs mujoco; ``--quick`` runs 60 contacts and 20 pairs).

Plant: :class:`ismo.sim.mujoco_plant.MujocoPlant` of the Panda (fingers locked), 0.5 ms
implicitfast steps, joint damping 0.05 N m s/rad and friction loss 0.1 N m that the
observer's model does not have (as bench_contact.py). A computed-torque PD on the
Pinocchio model holds or moves the arm. Ground truth: pushes through ``xfrc_applied`` at
points sampled on the links' collision meshes (``ContactSurface.from_robot`` with
another seed than the localizer's, so truth points are not the localizer's candidates),
10–30 N, within 30° of the inward normal (uniform in the cone), held 0.3 s with 20 ms
ramps. Half the contacts at rest (a new random configuration before each), half while
the arm follows a multi-sine. The ISMO runs with the library defaults
(``ismo.default_gains``, default extraction filter and bandwidth); the localizer's noise
is the per-joint RMS of the ISMO's estimate over 10 s of contact-free motion.

Per contact the figures use the localizer's output at the last held sample (full
force): link right, ‖point − truth‖, |‖f̂‖ − ‖f‖|/‖f‖ and the angle between f̂ and f.
"""

from __future__ import annotations

import argparse
import logging
import math
import platform
import sys
import time

import numpy as np
import pinocchio as pin

import ismo
from ismo import ContactLocalizer, IntegralSlidingModeObserver, Robot
from ismo.contact import contact_wrench
from ismo.localization import ContactSurface
from ismo.sim.mujoco_plant import MujocoPlant, Push
from ismo.sim.sensors import EncoderQuantization

logging.getLogger("trimesh").setLevel(logging.ERROR)

DT = 1e-3
HOLD = 0.3
RAMP = 0.02
Q_HOME = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
TARGET_LINKS = (
    "panda_link3",
    "panda_link4",
    "panda_link5",
    "panda_link6",
    "panda_link7",
    "panda_hand",
)
BASE_LINKS = ("panda_link1", "panda_link2")
SENSORS = {
    "paper encoder": EncoderQuantization.paper(),
    "17-bit encoder": EncoderQuantization(counts_per_revolution=2.0**17, gear_ratio=1.0),
}


def multisine(t: float, home: np.ndarray, amp: np.ndarray) -> tuple[np.ndarray, ...]:
    w = 2 * math.pi * np.array([0.11, 0.17, 0.13, 0.19, 0.23, 0.29, 0.31])[: len(home)]
    return home + amp * np.sin(w * t), amp * w * np.cos(w * t), -amp * w * w * np.sin(w * t)


class Reference:
    """Piecewise min-jerk moves between held configurations, or a multi-sine."""

    def __init__(self, home, amp=None, stops=None, move=0.35):
        self.home, self.amp, self.stops, self.move = home, amp, stops, move

    def __call__(self, t):
        if self.stops is None:
            return multisine(t, self.home, self.amp)
        times, qs = self.stops
        i = int(np.searchsorted(times, t, side="right")) - 1
        if i < 0:
            return qs[0], 0 * qs[0], 0 * qs[0]
        q0 = qs[i] if i == 0 else qs[i - 1]
        q1 = qs[i]
        s = min(1.0, (t - times[i]) / self.move)
        p = 10 * s**3 - 15 * s**4 + 6 * s**5
        dp = (30 * s**2 - 60 * s**3 + 30 * s**4) / self.move if s < 1 else 0.0
        ddp = (60 * s - 180 * s**2 + 120 * s**3) / self.move**2 if s < 1 else 0.0
        return q0 + p * (q1 - q0), dp * (q1 - q0), ddp * (q1 - q0)


def controller(robot: Robot, ref):
    def control(t, q, v):
        qd, vd, ad = ref(t)
        a = ad + 20.0 * (vd - v) + 100.0 * (qd - q)
        return robot.mass_matrix(q) @ a + robot.nonlinear_effects(q, v)

    return control


def random_direction_in_cone(rng, axis, half_angle):
    cos_a = rng.uniform(math.cos(half_angle), 1.0)
    sin_a = math.sqrt(1 - cos_a**2)
    phi = rng.uniform(0, 2 * math.pi)
    helper = np.eye(3)[int(np.argmin(np.abs(axis)))]
    e1 = np.cross(axis, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    return cos_a * axis + sin_a * (math.cos(phi) * e1 + math.sin(phi) * e2)


def world_pose(robot, q, link):
    data = robot.model.createData()
    fid = robot.model.getFrameId(link)
    pin.framesForwardKinematics(robot.model, data, q)
    m = data.oMf[fid]
    return np.array(m.rotation), np.array(m.translation)


def make_contact(rng, robot, truth, links, q_at_start, start):
    link = links[rng.integers(len(links))]
    li = truth.links.index(link)
    k = rng.choice(np.flatnonzero(truth.link_of == li))
    p_link, n_link = truth.points_link[k], truth.normals_link[k]
    rot, pos = world_pose(robot, q_at_start, link)
    inward = -(rot @ n_link)
    f = rng.uniform(10.0, 30.0) * random_direction_in_cone(rng, inward, math.radians(30))
    push = Push(start=start, duration=HOLD, force=f, frame=link, point=p_link, ramp=RAMP)
    return {"push": push, "link": link, "point_link": p_link, "force": f}


SPREAD = np.array([0.8, 0.4, 0.8, 0.5, 1.0, 0.5, 1.0])  # random poses around Q_HOME [rad]
MOVE, SETTLE, GAP = 0.8, 0.3, 0.25  # rest schedule [s]


def random_config(rng, robot):
    lo, hi = robot.position_limits
    q = Q_HOME + SPREAD * rng.uniform(-1, 1, robot.nv)
    return np.clip(q, lo + 0.1, hi - 0.1)


def schedule(rng, robot, truth, n, moving, links, pair=False):
    """Contacts (one, or two on different links 0.1 s apart) and the reference of a run.

    At rest: a 0.8 s min-jerk move to a new random pose, 0.3 s to settle, then two
    contacts held 0.3 s with 0.25 s between them. Moving: a contact every 0.65 s while the
    arm follows the multi-sine.
    """
    contacts = []
    stops_t, stops_q = [0.0], [Q_HOME]
    amp = np.array([0.3, 0.15, 0.2, 0.2, 0.3, 0.2, 0.4])
    extra = 0.1 if pair else 0.0
    t = 0.6
    for i in range(n):
        if moving:
            start = t + 0.15
            q_start = multisine(start, Q_HOME, amp)[0]
            t += 0.65 + extra
        else:
            if i % 2 == 0:
                stops_t.append(t)
                stops_q.append(random_config(rng, robot))
                t += MOVE + SETTLE
            start = t
            q_start = stops_q[-1]
            t += HOLD + GAP + extra
        first = make_contact(rng, robot, truth, links, q_start, start)
        group = [first]
        if pair:
            others = tuple(x for x in links if x != first["link"])
            group.append(make_contact(rng, robot, truth, others, q_start, start + 0.1))
        contacts.append(group)
    duration = t + 0.3
    ref = (
        Reference(Q_HOME, amp=amp)
        if moving
        else Reference(Q_HOME, stops=(np.array(stops_t), np.array(stops_q)), move=MOVE)
    )
    return contacts, ref, duration


def simulate(plant, robot, contacts, ref, duration):
    pushes = [c["push"] for g in contacts for c in g]
    q0, v0 = ref(0.0)[:2]
    return plant.simulate(
        controller(robot, ref), q0=q0, v0=v0, duration=duration, dt=DT, pushes=pushes
    )


def evaluate(result, run_t, contacts, robot):
    """Per contact group: the localizer's estimate at the last sample where all are held."""
    rows = []
    for group in contacts:
        # The end of the plateau (the ramp down starts RAMP before the end).
        t_end = min(c["push"].start + c["push"].duration for c in group) - RAMP - DT
        k = int(round(t_end / DT))
        est = []
        for slot in range(2):
            li = result.link_index[k, slot]
            if li < 0:
                continue
            est.append(
                {
                    "link": result.links[li],
                    "point": result.point[k, slot],
                    "force": result.force[k, slot],
                    "ambiguous": bool(result.ambiguous[k, slot]),
                }
            )
        truth = []
        for c in group:
            rot, pos = world_pose(robot, result_q[k], c["link"])
            truth.append({**c, "point": pos + rot @ c["point_link"]})
        rows.append((truth, est))
    return rows


result_q: np.ndarray = np.zeros((0, 7))


def single_figures(rows):
    link_ok, perr, ferr, aerr, flagged, wrong_unflagged, missed = [], [], [], [], [], [], 0
    for truth, est in rows:
        tr = truth[0]
        if not est:
            missed += 1
            link_ok.append(False)
            flagged.append(False)
            wrong_unflagged.append(False)
            continue
        e = est[0]
        ok = e["link"] == tr["link"]
        link_ok.append(ok)
        d = float(np.linalg.norm(e["point"] - tr["point"]))
        perr.append(d)
        fm = float(np.linalg.norm(tr["force"]))
        ferr.append(abs(float(np.linalg.norm(e["force"])) - fm) / fm)
        cosang = float(e["force"] @ tr["force"]) / (np.linalg.norm(e["force"]) * fm + 1e-300)
        aerr.append(math.degrees(math.acos(max(-1.0, min(1.0, cosang)))))
        flagged.append(e["ambiguous"])
        wrong_unflagged.append((not ok or d > 0.05) and not e["ambiguous"])
    return {
        "link": float(np.mean(link_ok)),
        "point_median": float(np.median(perr)) if perr else math.nan,
        "point_p90": float(np.percentile(perr, 90)) if perr else math.nan,
        "force_median": float(np.median(ferr)) if ferr else math.nan,
        "angle_median": float(np.median(aerr)) if aerr else math.nan,
        "flagged": float(np.mean(flagged)),
        "wrong_unflagged": float(np.mean(wrong_unflagged)),
        "missed": missed,
        "n": len(rows),
    }


def per_link(rows):
    out = {}
    for truth, est in rows:
        name = truth[0]["link"]
        ok = bool(est) and est[0]["link"] == name
        d = float(np.linalg.norm(est[0]["point"] - truth[0]["point"])) if est else math.nan
        out.setdefault(name, []).append((ok, d, bool(est) and est[0]["ambiguous"]))
    return out


def run_observer(robot, gains, q, tau):
    obs = IntegralSlidingModeObserver(robot, gains, DT)
    return obs.estimate(q, tau)


def main() -> int:
    global result_q
    ap = argparse.ArgumentParser()
    ap.add_argument("--contacts", type=int, default=500)
    ap.add_argument("--pairs", type=int, default=100)
    ap.add_argument("--base-contacts", type=int, default=100)
    ap.add_argument(
        "--part",
        choices=("single", "base", "pairs", "free", "cost", "all"),
        default="all",
        help="run one part (each stays under 10 minutes)",
    )
    ap.add_argument(
        "--friction-loss",
        type=float,
        default=0.1,
        help="the plant's dry friction per joint [N m] (bench_contact: 0.1)",
    )
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    if args.quick:
        args.contacts, args.pairs, args.base_contacts = 60, 20, 20
    parts = ("single", "base", "pairs", "free", "cost") if args.part == "all" else (args.part,)
    t_start = time.perf_counter()
    robot = Robot.from_example_robot_data(
        "panda", locked_joints=("panda_finger_joint1", "panda_finger_joint2")
    )
    print(
        f"# bench_localize: {platform.machine()}, CPython {platform.python_version()}, "
        f"ismo {ismo.__version__}; 2 cores shared; parts {', '.join(parts)}; plant friction "
        f"loss {args.friction_loss} N m, damping 0.05 N m s/rad"
    )
    gains = ismo.default_gains(robot, DT).gains
    truth = ContactSurface.from_robot(robot, seed=12345)
    plant = MujocoPlant(robot, timestep=5e-4, joint_damping=0.05, friction_loss=args.friction_loss)
    rng = np.random.default_rng(25)
    amp = np.array([0.3, 0.15, 0.2, 0.2, 0.3, 0.2, 0.4])
    free_ref = Reference(Q_HOME, amp=amp)
    free = plant.simulate(
        controller(robot, free_ref), q0=free_ref(0)[0], v0=free_ref(0)[1], duration=10.5, dt=DT
    )
    runs = {}
    half = args.contacts // 2
    for name, n, moving, links, pair, part in (
        ("rest", half, False, TARGET_LINKS, False, "single"),
        ("moving", args.contacts - half, True, TARGET_LINKS, False, "single"),
        ("base", args.base_contacts, False, BASE_LINKS, False, "base"),
        ("pairs", args.pairs, False, TARGET_LINKS, True, "pairs"),
        ("cost", 2, False, ("panda_link5",), False, "cost"),
    ):
        if part not in parts:
            continue
        contacts, ref, duration = schedule(rng, robot, truth, n, moving, links, pair)
        t0 = time.perf_counter()
        runs[name] = (contacts, simulate(plant, robot, contacts, ref, duration))
        print(f"MuJoCo run {name}: {duration:.0f} s simulated in {time.perf_counter() - t0:.0f} s")
    rows_out = []
    for case, sensor in SENSORS.items():
        if not runs:
            break
        q_free = sensor.apply(free.q_true)
        est_free = run_observer(robot, gains, q_free, free.tau)
        cal = free.t >= 0.5
        loc = ContactLocalizer.from_contact_free_run(robot, est_free.tau_ext[cal], DT)
        print(f"{case}: noise [N m] " + ", ".join(f"{x:.3f}" for x in loc.noise))
        figures = {}
        for name, (contacts, run) in runs.items():
            if name == "cost" or (case != "paper encoder" and name == "pairs"):
                continue
            q = sensor.apply(run.q_true)
            est = run_observer(robot, gains, q, run.tau)
            t0 = time.perf_counter()
            res = loc.localize(q, est.tau_ext, t=run.t, valid=est.valid)
            wall = time.perf_counter() - t0
            result_q = run.q_true
            figures[name] = evaluate(res, run.t, contacts, robot)
            print(f"{case} / {name}: localized {len(run.t)} samples in {wall:.0f} s")
        strict = case == "paper encoder"
        if "rest" in figures:
            rows_out += single_rows(case, strict, figures)
        if "base" in figures:
            fb = single_figures(figures["base"])
            rows_out.append(
                (case, f"links 1–2 ({fb['n']}): wrong and unflagged (link wrong or > 5 cm)",
                 f"{100 * fb['wrong_unflagged']:.1f} % (link right {100 * fb['link']:.0f} %, "
                 f"flagged {100 * fb['flagged']:.0f} %, not detected {fb['missed']})",
                 "≤ 2 %", "yes" if fb["wrong_unflagged"] <= 0.02 else "**NO**")
            )  # fmt: skip
        if "pairs" in figures:
            both = []
            for truth_g, est in figures["pairs"]:
                want = sorted(c["link"] for c in truth_g)
                got = sorted(e["link"] for e in est)
                both.append(want == got)
            rows_out.append(
                (case, f"two simultaneous contacts ({len(both)}; the second 0.1 s after the "
                 "first), both links right", f"{100 * np.mean(both):.0f} %", "≥ 80 %",
                 "yes" if np.mean(both) >= 0.8 else "**NO**")
            )  # fmt: skip
        if strict and "cost" in runs:
            cost_ratio = tracking_cost(robot, loc, runs["cost"])
            rows_out.append(
                (case, "per-sample cost of tracking a held contact / pinocchio.rnea",
                 f"{cost_ratio:.0f}×", "≤ 200×", "yes" if cost_ratio <= 200 else "**NO**")
            )  # fmt: skip
    if "free" in parts:
        rows_out += free_motion(robot, gains, args.friction_loss)
    print("\n| sensors | metric | measured | target | met |\n|---|---|---|---|---|")
    for r in rows_out:
        print("| " + " | ".join(r) + " |")
    print(f"\ntotal run time {time.perf_counter() - t_start:.0f} s")
    return 0


def single_rows(case, strict, figures):
    single = figures["rest"] + figures["moving"]
    fs = single_figures(single)
    fr, fm = single_figures(figures["rest"]), single_figures(figures["moving"])
    link_t, med_t = (0.98, 0.02) if strict else (0.95, 0.03)
    rows = [
        (case, f"link right, {fs['n']} contacts links 3–7 + hand (rest / moving)",
         f"{100 * fs['link']:.1f} % ({100 * fr['link']:.1f} / {100 * fm['link']:.1f})",
         f"≥ {100 * link_t:.0f} %", "yes" if fs["link"] >= link_t else "**NO**"),
        (case, "point error median", f"{100 * fs['point_median']:.1f} cm "
         f"({100 * fr['point_median']:.1f} / {100 * fm['point_median']:.1f})",
         f"≤ {100 * med_t:.0f} cm", "yes" if fs["point_median"] <= med_t else "**NO**"),
    ]  # fmt: skip
    if strict:
        rows += [
            (case, "point error 90th percentile", f"{100 * fs['point_p90']:.1f} cm",
             "≤ 5 cm", "yes" if fs["point_p90"] <= 0.05 else "**NO**"),
            (case, "force magnitude error median", f"{100 * fs['force_median']:.1f} %",
             "≤ 10 %", "yes" if fs["force_median"] <= 0.10 else "**NO**"),
            (case, "force direction error median", f"{fs['angle_median']:.1f}°",
             "≤ 15°", "yes" if fs["angle_median"] <= 15 else "**NO**"),
        ]  # fmt: skip
    rows.append(
        (case, "flagged ambiguous / not detected / wrong and unflagged (info)",
         f"{100 * fs['flagged']:.1f} % / {fs['missed']} / {100 * fs['wrong_unflagged']:.1f} %",
         "—", "info")
    )  # fmt: skip
    for link, vals in sorted(per_link(single).items()):
        arr = np.array(vals, dtype=float)
        rows.append(
            (case, f"  {link} ({len(arr)}): link right / point median / flagged",
             f"{100 * arr[:, 0].mean():.0f} % / {100 * np.nanmedian(arr[:, 1]):.1f} cm / "
             f"{100 * arr[:, 2].mean():.0f} %", "—", "info")
        )  # fmt: skip
    return rows


def tracking_cost(robot, loc, run_entry):
    contacts, run = run_entry
    sensor = SENSORS["paper encoder"]
    gains = ismo.default_gains(robot, DT).gains
    q = sensor.apply(run.q_true)  # the run's own samples: a held contact at rest
    est = run_observer(robot, gains, q, run.tau)
    push = contacts[0][0]["push"]
    k0 = int(round((push.start + 0.1) / DT))
    loc.reset()
    for k in range(int(round(push.start / DT)), k0):
        loc.update(q[k], est.tau_ext[k])
    ks = range(k0, k0 + 150)
    t0 = time.perf_counter()
    for k in ks:
        loc.update(q[k], est.tau_ext[k])
    per = (time.perf_counter() - t0) / len(ks)
    model, data = robot.model, robot.model.createData()
    v = np.zeros(robot.nv)
    n = 3000
    t0 = time.perf_counter()
    for _ in range(n):
        pin.rnea(model, data, q[k0], v, v)
    rnea = (time.perf_counter() - t0) / n
    print(f"tracking {1e6 * per:.0f} µs per sample, rnea {1e6 * rnea:.2f} µs")
    return per / rnea


def free_motion(robot_panda, gains_panda, friction_loss):
    rows = []
    sensor = SENSORS["paper encoder"]
    ur10 = Robot.from_example_robot_data("ur10")
    for name, robot, frame, home, amp in (
        # Panda: joint 4 sweeps to −0.1 rad (stretched elbow), joint 6 through 0 and the
        # wrist near its singular pose.
        ("Panda", robot_panda, "panda_hand", np.array([0.0, 0.2, 0.0, -1.2, 0.0, 0.9, 0.8]),
         np.array([0.4, 0.3, 0.3, 1.1, 0.5, 0.9, 0.5])),
        # UR10: wrist 2 (joint 5) and the elbow (joint 3) sweep through 0 (singular).
        ("UR10", ur10, "tool0", np.array([0.0, -1.2, 0.4, -1.0, 0.0, 0.0]),
         np.array([0.5, 0.3, 0.6, 0.5, 0.8, 0.5])),
    ):  # fmt: skip
        gains = gains_panda if robot is robot_panda else ismo.default_gains(robot, DT).gains
        plant = MujocoPlant(robot, timestep=5e-4, joint_damping=0.05, friction_loss=friction_loss)
        ref = Reference(home, amp=amp)
        run = plant.simulate(
            controller(robot, ref), q0=ref(0)[0], v0=ref(0)[1], duration=40.5, dt=DT
        )
        q = sensor.apply(run.q_true)
        est = run_observer(robot, gains, q, run.tau)
        cal = (run.t >= 0.5) & (run.t < 10.5)
        test = run.t >= 10.5
        loc = ContactLocalizer.from_contact_free_run(robot, est.tau_ext[cal], DT)
        res = loc.localize(q[test], est.tau_ext[test], valid=est.valid[test])
        n_contact = int(np.count_nonzero(res.in_contact))
        noise = np.sqrt(np.mean(est.tau_ext[cal] ** 2, axis=0))
        cw = contact_wrench(robot, q[test], est.tau_ext[test], frame, noise=noise)
        ratio = cw.force_norm / cw.noise_floor
        crest = cw.force_norm.max() / math.sqrt(float(np.mean(cw.force_norm**2)))
        cal_cw = contact_wrench(robot, q[cal], est.tau_ext[cal], frame, noise=noise)
        floor_cal = math.sqrt(float(np.mean(cal_cw.force_norm**2)))
        old = contact_wrench(robot, q[test], est.tau_ext[test], frame)
        rows += [
            (name, "free motion 30 s: samples with a contact reported", f"{n_contact}",
             "0", "yes" if n_contact == 0 else "**NO**"),
            (name, "free motion: max ‖F‖ over the 30 s / noise floor = RMS ‖F‖ of the "
             "calibration's 10 s (contact_wrench, noise=)",
             f"{cw.force_norm.max() / floor_cal:.2f} (max {cw.force_norm.max():.1f} N, floor "
             f"{floor_cal:.1f} N; max / RMS over the 30 s {crest:.2f}; σ_min down to "
             f"{cw.sigma_min.min():.4f})", "≤ 3",
             "yes" if cw.force_norm.max() <= 3 * floor_cal else "**NO**"),
            (name, "free motion: max ‖F‖ / per-sample noise_floor (stricter, pose by pose)",
             f"{ratio.max():.2f} (noise_floor {np.median(cw.noise_floor):.1f}–"
             f"{cw.noise_floor.max():.1f} N)", "—", "info"),
            (name, "free motion: max ‖F‖ without noise= (damped LS, before)",
             f"{old.force_norm.max():.0f} N", "—", "info"),
        ]  # fmt: skip
    return rows


if __name__ == "__main__":
    sys.exit(main())
