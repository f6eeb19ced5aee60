"""Tests of ismo.localization: the contact surface, the localizer, the CLI (issue 25)."""

from __future__ import annotations

import csv
import logging
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import ismo
from ismo import ContactLocalizer, ContactSurface, LocalizerSettings, Robot
from ismo.cli import main
from ismo.errors import InvalidParameterError, URDFError
from ismo.localization.geometry import urdf_path
from ismo.model.dynamics import point_map

logging.getLogger("trimesh").setLevel(logging.ERROR)
DT = 1e-3
Q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])


@pytest.fixture(scope="module")
def surface(panda: Robot) -> ContactSurface:
    return ContactSurface.from_robot(panda)


def _push(robot: Robot, surface: ContactSurface, link: str, q, force_in: float, k: int = 0):
    """Exact τ = J_pᵀ f of a push of ``force_in`` [N] along −n at the k-th point of link."""
    li = surface.link_index(link)
    idx = int(np.flatnonzero(surface.link_of == li)[k])
    rot, pos, jac = robot.dynamics().joint_jacobians(q, surface.link_joint[[li]])
    r = rot[0] @ surface.points_joint[idx]
    f = -force_in * (rot[0] @ surface.normals_joint[idx])
    return (point_map(r) @ jac[0]).T @ f, r + pos[0], f


def test_point_map_is_the_jacobian_of_a_point_and_its_dual(panda: Robot) -> None:
    model = pin.Model(panda.model)
    jid = 5
    offset = pin.SE3(np.eye(3), np.array([0.03, -0.02, 0.07]))
    fid = model.addFrame(pin.Frame("probe", jid, 0, offset, pin.FrameType.OP_FRAME))
    data = model.createData()
    q = np.random.default_rng(1).uniform(-1, 1, 7)
    ref = pin.computeFrameJacobian(model, data, q, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    rot, pos, jac = panda.dynamics().joint_jacobians(q, np.array([jid]))
    r = rot[0] @ offset.translation
    assert np.allclose(point_map(r) @ jac[0], ref[:3], atol=1e-12)
    f = np.array([1.0, -2.0, 3.0])
    wrench = point_map(r).T @ f
    assert np.allclose(wrench, np.r_[f, np.cross(r, f)])


def test_joint_jacobians_match_pinocchio(panda: Robot) -> None:
    q = np.random.default_rng(2).uniform(-1, 1, 7)
    rot, pos, jac = panda.dynamics().joint_jacobians(q, np.arange(1, 8))
    data = panda.model.createData()
    pin.computeJointJacobians(panda.model, data, q)
    for i, jid in enumerate(range(1, 8)):
        want = pin.getJointJacobian(panda.model, data, jid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        assert np.allclose(jac[i], want, atol=1e-12)
        assert np.allclose(pos[i], data.oMi[jid].translation)


def test_surface_samples_every_moving_link_with_unit_normals(surface: ContactSurface) -> None:
    assert "panda_link0" not in surface.links  # fixed to the world
    for name in ("panda_link1", "panda_link7", "panda_hand", "panda_leftfinger"):
        assert name in surface.links  # meshes and the fingers' boxes
    assert np.allclose(np.linalg.norm(surface.normals_link, axis=1), 1.0)
    assert "panda_hand_tcp" in surface.missing  # a frame without geometry
    # Points lie on the link's mesh: the nearest vertex is within a facet's size.
    mesh = surface.meshes[surface.link_index("panda_link4")]
    pts = surface.points_link[surface.link_of == surface.link_index("panda_link4")]
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    assert np.all(pts >= lo - 1e-9) and np.all(pts <= hi + 1e-9)
    # Normals point outward: away from the mesh's centroid on this convex hull.
    assert np.mean(np.sum((pts - mesh.vertices.mean(axis=0)) * surface.normals_link[
        surface.link_of == surface.link_index("panda_link4")], axis=1) > 0) > 0.95  # fmt: skip


def test_a_urdf_without_collision_geometry_is_refused(panda: Robot, tmp_path: Path) -> None:
    text = urdf_path(panda).read_text()
    import re

    stripped = re.sub(r"<collision>.*?</collision>", "", text, flags=re.S)
    path = tmp_path / "bare.urdf"
    path.write_text(stripped)
    with pytest.raises(URDFError, match="no <collision> geometry"):
        ContactSurface.from_robot(panda, urdf=path)


@pytest.mark.parametrize("link", ["panda_link6", "panda_link7", "panda_hand"])
def test_a_held_push_is_located(panda: Robot, surface: ContactSurface, link: str) -> None:
    loc = ContactLocalizer(panda, 0.02, DT, surface=surface)
    tau, x, f = _push(panda, surface, link, Q, 20.0, k=7)
    noise = np.random.default_rng(3).normal(0.0, 0.02, (80, 7))
    res = loc.localize(np.tile(Q, (80, 1)), tau + noise)
    k = 79
    assert res.links[res.link_index[k, 0]] == link
    assert np.linalg.norm(res.point[k, 0] - x) < 0.015
    assert np.linalg.norm(res.force[k, 0] - f) < 0.1 * 20.0
    assert res.residual[k] < 0.2
    assert not res.in_contact[:4].any()  # debounced: declared on the 5th sample above


def test_release_and_a_second_contact(panda: Robot, surface: ContactSurface) -> None:
    loc = ContactLocalizer(panda, 0.02, DT, surface=surface)
    t1, _, _ = _push(panda, surface, "panda_link4", Q, 25.0, k=40)
    t2, _, _ = _push(panda, surface, "panda_hand", Q, 20.0, k=3)
    tau = np.zeros((700, 7))
    tau[20:300] += t1
    tau[150:300] += t2
    res = loc.localize(np.tile(Q, (700, 1)), tau)
    assert res.n_contacts[140] == 1
    assert res.links[res.link_index[140, 0]] == "panda_link4"
    both = sorted(res.links[i] for i in res.link_index[290])
    assert both == ["panda_hand", "panda_link4"]
    assert not res.in_contact[-100:].any()  # released (after the 30 ms filter's decay)
    assert not loc._state.active


def test_a_push_near_the_base_is_flagged_ambiguous(panda: Robot, surface: ContactSurface) -> None:
    loc = ContactLocalizer(panda, 0.02, DT, surface=surface)
    tau, _, _ = _push(panda, surface, "panda_link2", Q, 25.0, k=10)
    res = loc.localize(np.tile(Q, (60, 1)), np.tile(tau, (60, 1)))
    assert res.in_contact[-1]
    assert res.ambiguous[-1, 0]  # 2 joint torques cannot place 5 unknowns


def test_no_contact_in_noise_only(panda: Robot, surface: ContactSurface) -> None:
    rng = np.random.default_rng(4)
    free = rng.normal(0.0, 0.05, (500, 7))
    loc = ContactLocalizer.from_contact_free_run(panda, free, DT, surface=surface)
    res = loc.localize(np.tile(Q, (500, 1)), rng.normal(0.0, 0.05, (500, 7)))
    assert not res.in_contact.any()


def test_settings_are_checked() -> None:
    with pytest.raises(InvalidParameterError, match="release"):
        LocalizerSettings(threshold=3.0, release=4.0)
    with pytest.raises(InvalidParameterError):
        LocalizerSettings(friction=0.0)


def test_noise_must_be_positive(panda: Robot, surface: ContactSurface) -> None:
    with pytest.raises(InvalidParameterError, match="from_contact_free_run"):
        ContactLocalizer(panda, 0.0, DT, surface=surface)


def test_contact_wrench_force_only_and_noise_floor(panda: Robot) -> None:
    f = np.array([3.0, -4.0, 12.0])
    tau = ismo.joint_torque_from_wrench(panda, Q, np.r_[f, 0, 0, 0], "panda_hand")
    est = ismo.contact_wrench(panda, Q, tau, "panda_hand", component="force")
    assert np.allclose(est.force[0], f, atol=1e-9) and np.allclose(est.moment[0], 0.0)
    assert est.component == "force"
    # At a singular pose (stretched arm), noise alone must not make thousands of newtons.
    lo, hi = panda.position_limits
    cands = np.random.default_rng(6).uniform(lo, hi, (400, 7))
    sig = ismo.contact_wrench(panda, cands, np.zeros((400, 7)), "panda_hand").sigma_min
    q_sing = cands[int(np.argmin(sig))]  # the most singular of 400 random poses
    noise = np.random.default_rng(5).normal(0.0, 0.3, (200, 7))
    qs = np.tile(q_sing, (200, 1))
    bare = ismo.contact_wrench(panda, qs, noise, "panda_hand")
    safe = ismo.contact_wrench(panda, qs, noise, "panda_hand", noise=0.3)
    assert bare.force_norm.max() > 100.0  # the damped least squares amplifies the noise
    assert safe.noise_floor is not None
    assert safe.force_norm.max() <= 3.0 * safe.noise_floor.max()
    assert safe.noise_floor.max() <= ismo.contact.DEFAULT_FORCE_SCALE  # bounded by s/2 per axis
    # Where it is observable the weighted solve still returns the force.
    good = ismo.contact_wrench(panda, Q, tau, "panda_hand", noise=0.01)
    assert np.allclose(good.force[0], f, rtol=0.02, atol=0.1)


def test_frame_jacobians_is_exported(panda: Robot) -> None:
    jac = ismo.frame_jacobians(panda, Q, "panda_hand")
    assert jac.shape == (1, 6, 7)


def test_cli_localize_writes_contacts_and_figure(
    panda: Robot, surface: ContactSurface, tmp_path: Path
) -> None:
    n = 1500
    t = np.arange(n) * DT
    tau_ext = np.zeros((n, 7))
    push, _, _ = _push(panda, surface, "panda_link7", Q, 20.0, k=5)
    tau_ext[1100:1400] = push
    g = panda.gravity(Q)
    tau = g - tau_ext  # at rest: M q̈ + G = τ + τ_ext with q̈ = 0
    names = panda.joint_names
    path = tmp_path / "log.csv"
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t", *(f"q_{j}" for j in names), *(f"tau_{j}" for j in names)])
        for k in range(n):
            w.writerow([f"{t[k]:.4f}", *Q, *tau[k]])
    out, fig = tmp_path / "contacts.csv", tmp_path / "contacts.png"
    code = main(
        ["localize", "--robot", "panda", "--locked-joint", "panda_finger_joint1",
         "panda_finger_joint2", "--log", str(path), "--out", str(out), "--plot", str(fig)]
    )  # fmt: skip
    assert code == 0
    rows = list(csv.DictReader(out.open()))
    assert list(rows[0]) == list(ismo.localization.cli.COLUMNS)
    touched = [r for r in rows if r["link"]]
    assert touched and {r["link"] for r in touched[-50:]} == {"panda_link7"}
    assert all(math.isfinite(float(r["force_x"])) for r in touched)
    assert fig.stat().st_size > 10_000
