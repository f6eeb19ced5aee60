"""The figure of docs/localization.md: three pushes on the Panda at rest, located.

Run: ``python tests/benchmarks/figure_localize.py [--out docs/figures/localization.png]``
(needs mujoco; about a minute). The same plant, observer and localizer as bench_localize.py:
pushes of 20 N on panda_link5, panda_hand and panda_link3 (one after the other, 0.4 s
each), paper encoder, default ISMO; the figure is drawn at the hand push.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

import numpy as np

from ismo import ContactLocalizer, IntegralSlidingModeObserver, Robot, default_gains
from ismo.localization import ContactSurface
from ismo.localization.plotting import plot_contacts
from ismo.sim.mujoco_plant import MujocoPlant, Push
from ismo.sim.sensors import EncoderQuantization

logging.getLogger("trimesh").setLevel(logging.ERROR)
DT = 1e-3
Q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=Path("docs/figures/localization.png"))
    args = ap.parse_args()
    robot = Robot.from_example_robot_data(
        "panda", locked_joints=("panda_finger_joint1", "panda_finger_joint2")
    )
    surface = ContactSurface.from_robot(robot, seed=7)
    plant = MujocoPlant(robot, timestep=5e-4, joint_damping=0.05, friction_loss=0.1)
    import pinocchio as pin

    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, Q)
    pushes = []
    for start, link, k in (
        (1.5, "panda_link5", 100),
        (2.3, "panda_hand", 60),
        (3.1, "panda_link3", 30),
    ):
        li = surface.link_index(link)
        idx = int(np.flatnonzero(surface.link_of == li)[k])
        rot = data.oMf[robot.model.getFrameId(link)].rotation
        force = -20.0 * (rot @ surface.normals_link[idx])
        pushes.append(
            Push(start, 0.4, force, frame=link, point=surface.points_link[idx], ramp=0.02)
        )
        print(f"push {link} at {start} s: {np.round(force, 1)} N")

    def hold(t, q, v):
        return robot.mass_matrix(q) @ (100.0 * (Q - q) - 20.0 * v) + robot.nonlinear_effects(q, v)

    run = plant.simulate(hold, q0=Q, v0=np.zeros(7), duration=4.0, dt=DT, pushes=pushes)
    q = EncoderQuantization.paper().apply(run.q_true)
    est = IntegralSlidingModeObserver(robot, default_gains(robot, DT).gains, DT).estimate(
        q, run.tau
    )
    # The noise as bench_localize measures it: 10 s of contact-free multi-sine motion (a
    # window at rest would miss the dry friction the plant has and the model has not).
    from bench_localize import Q_HOME, Reference, controller

    ref = Reference(Q_HOME, amp=np.array([0.3, 0.15, 0.2, 0.2, 0.3, 0.2, 0.4]))
    free = plant.simulate(controller(robot, ref), q0=ref(0)[0], v0=ref(0)[1], duration=10.5,
                          dt=DT)  # fmt: skip
    obs = IntegralSlidingModeObserver(robot, default_gains(robot, DT).gains, DT)
    est_free = obs.estimate(EncoderQuantization.paper().apply(free.q_true), free.tau)
    loc = ContactLocalizer.from_contact_free_run(robot, est_free.tau_ext[free.t >= 0.5], DT)
    res = loc.localize(q, est.tau_ext, t=run.t, valid=est.valid)
    k = int(round(2.65 / DT))
    path = plot_contacts(
        robot,
        loc.surface,
        q,
        res,
        args.out,
        sample=k,
        title="Panda at rest, three 20 N pushes (paper encoder, default ISMO)",
    )
    for t_probe in (1.85, 2.65, 3.45):
        i = int(round(t_probe / DT))
        names = [res.links[j] for j in res.link_index[i] if j >= 0]
        print(
            f"t = {t_probe} s: {names}, ambiguous {res.ambiguous[i].tolist()}, "
            f"|f| = {np.linalg.norm(np.nan_to_num(res.force[i]), axis=1).round(1)} N"
        )
    print(f"figure: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
