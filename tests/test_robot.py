"""Robot: paper tables, Properties 1-5 of Section II-C, conversions, and URDF facts."""

from __future__ import annotations

import numpy as np
import pytest
import yourdfpy

from _helpers import doc_bound
from conftest import ALPHA, BETA, PANDA_FINGERS, random_state
from ismo import Friction, Robot, ShapeError
from ismo.model.robot import robots_dir

N_SAMPLES = 50


# ---------------------------------------------------------------- paper tables
def table1_mass_matrix(q: np.ndarray, *, typo: bool = False) -> np.ndarray:
    """Table I with Table III/IV; ``typo=True`` uses the printed m22 = a2 + b3 c3."""
    a1, a2, a3 = ALPHA
    b1, b2, b3 = BETA
    c2, c3, c23 = np.cos(q[1]), np.cos(q[2]), np.cos(q[1] + q[2])
    m11 = a1 + 2 * b1 * c23 + 2 * b2 * c2 + 2 * b3 * c3
    m12 = a2 + b1 * c23 + b2 * c2 + 2 * b3 * c3
    m13 = a3 + b1 * c23 + b3 * c3
    m22 = a2 + (1 if typo else 2) * b3 * c3
    m23 = a3 + b3 * c3
    m33 = a3
    return np.array([[m11, m12, m13], [m12, m22, m23], [m13, m23, m33]])


def table1_mass_matrix_dq(q: np.ndarray) -> np.ndarray:
    """dM/dq_k of the corrected Table I, shape (3, 3, 3) indexed [i, j, k]."""
    b1, b2, b3 = BETA
    s2, s3, s23 = np.sin(q[1]), np.sin(q[2]), np.sin(q[1] + q[2])
    d = np.zeros((3, 3, 3))
    # derivative w.r.t. q2
    d[:, :, 1] = [
        [-2 * b1 * s23 - 2 * b2 * s2, -b1 * s23 - b2 * s2, -b1 * s23],
        [-b1 * s23 - b2 * s2, 0, 0],
        [-b1 * s23, 0, 0],
    ]
    # derivative w.r.t. q3
    d[:, :, 2] = [
        [-2 * b1 * s23 - 2 * b3 * s3, -b1 * s23 - 2 * b3 * s3, -b1 * s23 - b3 * s3],
        [-b1 * s23 - 2 * b3 * s3, -2 * b3 * s3, -b3 * s3],
        [-b1 * s23 - b3 * s3, -b3 * s3, 0],
    ]
    return d


def table2_n(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Table II: n = C(q, q̇) q̇, with the γ of Table IV."""
    b1, b2, b3 = BETA
    g1, g2, g3, g4, g5, g6 = b2, b1, -b2, b3, -b1, -b3
    s2, s3, s23 = np.sin(q[1]), np.sin(q[2]), np.sin(q[1] + q[2])
    w1, w2, w3 = v[0], v[0] + v[1], v[0] + v[1] + v[2]
    n1 = (
        g1 * s2 * w1**2
        + g2 * s23 * w1**2
        + g3 * s2 * w2**2
        + g4 * s3 * w2**2
        + g5 * s23 * w3**2
        + g6 * s3 * w3**2
    )
    n2 = g1 * s2 * w1**2 + g2 * s23 * w1**2 + g4 * s3 * w2**2 + g6 * s3 * w3**2
    n3 = g2 * s23 * w1**2 + g4 * s3 * w2**2
    return np.array([n1, n2, n3])


def christoffel(dm: np.ndarray) -> np.ndarray:
    """Christoffel symbols of the first kind Γ[i, j, k] = ½(∂k Mij + ∂j Mik − ∂i Mjk)."""
    return 0.5 * (dm + dm.transpose(0, 2, 1) - dm.transpose(2, 0, 1))


def alt_coriolis(dm: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Another valid factorization of n: C̃ = Ṁ − ½ (∂(Mv)/∂q)ᵀ, i.e.

    C̃[i, j] = Σk ∂k Mij vk − ½ Σk ∂i Mjk vk. It satisfies C̃(q, v) v = n(q, v) but is
    not the Christoffel matrix, so Properties 4 and 5 fail for it.
    """
    return np.einsum("ijk,k->ij", dm, v) - 0.5 * np.einsum("jki,k->ij", dm, v)


def fd_mass_matrix_dq(robot: Robot, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central finite-difference dM/dq_k, shape (nv, nv, nv) indexed [i, j, k]."""
    d = np.empty((robot.nv,) * 3)
    for k in range(robot.nv):
        e = np.zeros(robot.nv)
        e[k] = h
        d[:, :, k] = (robot.mass_matrix(q + e) - robot.mass_matrix(q - e)) / (2 * h)
    return d


def test_paper_arm_matches_table1_corrected(paper_arm, rng):
    worst = 0.0
    for _ in range(N_SAMPLES):
        q = rng.uniform(-np.pi, np.pi, 3)
        np.testing.assert_allclose(paper_arm.mass_matrix(q), table1_mass_matrix(q), atol=1e-9)
        worst = max(worst, float(np.abs(paper_arm.mass_matrix(q) - table1_mass_matrix(q)).max()))
    assert worst < doc_bound("paper_arm.md", "observed below")  # the page quotes it


def test_paper_arm_matches_table2(paper_arm, rng):
    worst = 0.0
    for _ in range(N_SAMPLES):
        q = rng.uniform(-np.pi, np.pi, 3)
        v = rng.uniform(-3, 3, 3)
        n = paper_arm.coriolis_matrix(q, v) @ v
        np.testing.assert_allclose(n, table2_n(q, v), atol=1e-9)
        np.testing.assert_allclose(paper_arm.nonlinear_effects(q, v), table2_n(q, v), atol=1e-9)
        worst = max(worst, float(np.abs(paper_arm.nonlinear_effects(q, v) - table2_n(q, v)).max()))
    assert worst < doc_bound("paper_arm.md", "observed below")  # the page quotes it


def test_paper_arm_coriolis_is_christoffel(paper_arm, rng):
    for _ in range(N_SAMPLES):
        q = rng.uniform(-np.pi, np.pi, 3)
        v = rng.uniform(-3, 3, 3)
        c_ref = np.einsum("ijk,k->ij", christoffel(table1_mass_matrix_dq(q)), v)
        np.testing.assert_allclose(paper_arm.coriolis_matrix(q, v), c_ref, atol=1e-9)


def test_table1_m22_typo_breaks_property4(rng):
    """Property 4 implies q̇ᵀṀq̇ = 2 q̇ᵀn. Table II's n satisfies it only with m22 = a2 + 2b3c3.

    With the printed m22 = a2 + b3c3 the residual is exactly b3 sin(q3) q̇3 q̇2².
    """
    b3 = BETA[2]
    h = 1e-6
    worst_typo = 0.0
    for _ in range(N_SAMPLES):
        q = rng.uniform(-np.pi, np.pi, 3)
        v = rng.uniform(-3, 3, 3)
        n = table2_n(q, v)
        for typo in (False, True):
            mdot = (
                table1_mass_matrix(q + h * v, typo=typo) - table1_mass_matrix(q - h * v, typo=typo)
            ) / (2 * h)
            residual = v @ mdot @ v - 2 * v @ n
            if typo:
                expected = b3 * np.sin(q[2]) * v[2] * v[1] ** 2
                np.testing.assert_allclose(residual, expected, atol=1e-7)
                worst_typo = max(worst_typo, abs(residual))
            else:
                assert abs(residual) < 1e-7
    assert worst_typo > 0.05


def test_paper_arm_gravity_is_zero(paper_arm, rng):
    for _ in range(10):
        q = rng.uniform(-np.pi, np.pi, 3)
        np.testing.assert_array_equal(paper_arm.gravity(q), np.zeros(3))


# ---------------------------------------------------------------- Properties 1-5
def test_property1_mass_matrix_symmetric_positive_definite(any_robot, rng):
    eig_min, eig_max = np.inf, 0.0
    for _ in range(N_SAMPLES):
        q, _ = random_state(any_robot, rng)
        m = any_robot.mass_matrix(q)
        np.testing.assert_array_equal(m, m.T)
        eig = np.linalg.eigvalsh(m)
        eig_min, eig_max = min(eig_min, eig[0]), max(eig_max, eig[-1])
    assert 0.0 < eig_min <= eig_max < np.inf


def test_property2_coriolis_linear_and_bounded(any_robot, rng):
    ratios = []
    for _ in range(N_SAMPLES):
        q, v1 = random_state(any_robot, rng)
        v2 = rng.uniform(-2, 2, any_robot.nv)
        a, b = rng.normal(size=2)
        c_lin = any_robot.coriolis_matrix(q, a * v1 + b * v2)
        c_sum = a * any_robot.coriolis_matrix(q, v1) + b * any_robot.coriolis_matrix(q, v2)
        np.testing.assert_allclose(c_lin, c_sum, atol=1e-12 * (1 + np.abs(c_sum).max()))
        # ||C(q, v)|| <= sqrt(sum_k ||C(q, e_k)||²) ||v|| by linearity and Cauchy-Schwarz.
        basis = np.eye(any_robot.nv)
        bound = np.sqrt(sum(np.linalg.norm(any_robot.coriolis_matrix(q, e), 2) ** 2 for e in basis))
        ratio = np.linalg.norm(any_robot.coriolis_matrix(q, v1), 2) / np.linalg.norm(v1)
        assert ratio <= bound * (1 + 1e-12)
        ratios.append(ratio)
    assert np.isfinite(max(ratios))


def test_property4_mdot_minus_2c_skew_symmetric(any_robot, rng):
    h = 1e-5
    for _ in range(N_SAMPLES):
        q, v = random_state(any_robot, rng)
        mdot = (any_robot.mass_matrix(q + h * v) - any_robot.mass_matrix(q - h * v)) / (2 * h)
        s = mdot - 2 * any_robot.coriolis_matrix(q, v)
        scale = np.abs(mdot).max() + np.abs(s).max()
        assert np.abs(s + s.T).max() <= 1e-6 * scale
        z = rng.normal(size=any_robot.nv)
        assert abs(z @ s @ z) <= 1e-6 * scale * (z @ z)


def test_property5_holds_for_pinocchio_coriolis(any_robot, rng):
    """C(q, a) b = C(q, b) a: true for Pinocchio's (Christoffel) C to round-off."""
    worst = 0.0
    for _ in range(N_SAMPLES):
        q, a = random_state(any_robot, rng)
        b = rng.uniform(-2, 2, any_robot.nv)
        lhs = any_robot.coriolis_matrix(q, a) @ b
        rhs = any_robot.coriolis_matrix(q, b) @ a
        worst = max(worst, np.abs(lhs - rhs).max() / (1 + np.abs(lhs).max()))
    assert worst < 1e-12


def test_pinocchio_coriolis_equals_christoffel_fd(panda, rng):
    """On the Panda, Pinocchio's C equals the Christoffel C built from finite-difference dM/dq."""
    for _ in range(5):
        q, v = random_state(panda, rng)
        c_ref = np.einsum("ijk,k->ij", christoffel(fd_mass_matrix_dq(panda, q)), v)
        np.testing.assert_allclose(panda.coriolis_matrix(q, v), c_ref, atol=1e-7)


def test_property5_fails_for_non_christoffel_factorization(any_robot, rng):
    """C̃ = Ṁ − ½(∂(Mv)/∂q)ᵀ gives the same n = C̃v but violates Properties 4 and 5."""
    worst5 = worst4 = 0.0
    for _ in range(10):
        q, a = random_state(any_robot, rng)
        b = rng.uniform(-2, 2, any_robot.nv)
        dm = fd_mass_matrix_dq(any_robot, q)
        np.testing.assert_allclose(
            alt_coriolis(dm, a) @ a, any_robot.coriolis_matrix(q, a) @ a, atol=1e-7
        )
        d5 = alt_coriolis(dm, a) @ b - alt_coriolis(dm, b) @ a
        worst5 = max(worst5, np.abs(d5).max())
        s = np.einsum("ijk,k->ij", dm, a) - 2 * alt_coriolis(dm, a)
        worst4 = max(worst4, np.abs(s + s.T).max())
    assert worst5 > 1e-2
    assert worst4 > 1e-2


# ---------------------------------------------------------------- dynamics identities
def test_forward_inverse_dynamics_roundtrip(any_robot, rng):
    robot = any_robot.with_friction(
        Friction(np.full(any_robot.nv, 0.3), np.full(any_robot.nv, 0.1))
    )
    for _ in range(20):
        q, v = random_state(robot, rng)
        a = rng.normal(size=robot.nv)
        tau = robot.inverse_dynamics(q, v, a)
        np.testing.assert_allclose(robot.forward_dynamics(q, v, tau), a, atol=1e-9)
        m = robot.mass_matrix(q)
        np.testing.assert_allclose(tau, m @ a + robot.nonlinear_effects(q, v), atol=1e-9)


def test_nonlinear_effects_is_cv_plus_g_plus_f(any_robot, rng):
    fr = Friction(np.linspace(0.1, 0.5, any_robot.nv), np.full(any_robot.nv, 0.2))
    robot = any_robot.with_friction(fr)
    for _ in range(20):
        q, v = random_state(robot, rng)
        expected = robot.coriolis_matrix(q, v) @ v + robot.gravity(q) + fr(v)
        np.testing.assert_allclose(robot.nonlinear_effects(q, v), expected, atol=1e-10)
        np.testing.assert_allclose(robot.friction_torque(v), fr(v))


def test_results_are_new_arrays(paper_arm, rng):
    q, v = random_state(paper_arm, rng)
    m = paper_arm.mass_matrix(q)
    m_copy = m.copy()
    m[:] = 0.0
    c = paper_arm.coriolis_matrix(q, v)
    c[:] = 0.0
    np.testing.assert_array_equal(paper_arm.mass_matrix(q), m_copy)
    assert np.abs(paper_arm.coriolis_matrix(q, v)).max() > 0
    q_in = q.copy()
    assert paper_arm.to_pinocchio(q_in) is not q_in


def test_with_friction_shares_model(paper_arm):
    fr = Friction(np.ones(3), np.zeros(3))
    other = paper_arm.with_friction(fr)
    assert other.model is paper_arm.model
    assert other.data is not paper_arm.data
    assert other.friction == fr
    assert paper_arm.friction.is_zero
    assert other.joint_names == paper_arm.joint_names


# ---------------------------------------------------------------- URDF facts
def test_paper_arm_facts(paper_arm):
    assert paper_arm.nv == paper_arm.nq == 3
    assert paper_arm.joint_names == ("joint1", "joint2", "joint3")
    assert not paper_arm.continuous.any()
    lower, upper = paper_arm.position_limits
    np.testing.assert_array_equal(lower, -np.pi * np.ones(3))
    np.testing.assert_array_equal(upper, np.pi * np.ones(3))
    np.testing.assert_array_equal(paper_arm.velocity_limits, 3.0 * np.ones(3))
    np.testing.assert_array_equal(paper_arm.effort_limits, 60.0 * np.ones(3))
    assert (robots_dir() / "paper_arm.urdf").is_file()
    assert paper_arm.friction.is_zero


def _panda_urdf() -> str:
    import example_robot_data

    return example_robot_data.load("panda").urdf


@pytest.mark.parametrize("which", ["paper_arm", "panda"])
def test_limits_agree_with_yourdfpy(which, request):
    robot = request.getfixturevalue(which)
    path = robots_dir() / "paper_arm.urdf" if which == "paper_arm" else _panda_urdf()
    urdf = yourdfpy.URDF.load(
        path, build_scene_graph=False, load_meshes=False, load_collision_meshes=False
    )
    joints = {j.name: j for j in urdf.robot.joints}
    lower, upper = robot.position_limits
    for i, name in enumerate(robot.joint_names):
        lim = joints[name].limit
        assert lower[i] == lim.lower
        assert upper[i] == lim.upper
        assert robot.velocity_limits[i] == lim.velocity
        assert robot.effort_limits[i] == lim.effort
    # Pinocchio reads the same numbers.
    np.testing.assert_allclose(lower, robot.model.lowerPositionLimit)
    np.testing.assert_allclose(robot.velocity_limits, robot.model.velocityLimit)


def test_locking_reduces_model(panda):
    full = Robot.from_example_robot_data("panda")
    assert full.nv == 9
    assert full.joint_names[-2:] == PANDA_FINGERS
    assert panda.nv == 7
    assert panda.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert panda.position_limits[0].shape == (7,)
    # Locking builds a new model; the full one is untouched.
    assert full.model.nv == 9


def test_continuous_joint_robot():
    cont = Robot.from_example_robot_data("double_pendulum_continuous")
    rev = Robot.from_example_robot_data("double_pendulum")
    assert cont.nv == 2 and cont.nq == 4
    assert cont.continuous.all() and not rev.continuous.any()
    lower, upper = cont.position_limits
    assert np.all(lower == -np.inf) and np.all(upper == np.inf)
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.uniform(-10, 10, 2)  # unbounded angles
        v = rng.uniform(-2, 2, 2)
        q_pin = cont.to_pinocchio(q)
        np.testing.assert_allclose(q_pin, [np.cos(q[0]), np.sin(q[0]), np.cos(q[1]), np.sin(q[1])])
        wrapped = np.angle(np.exp(1j * q))
        np.testing.assert_allclose(cont.from_pinocchio(q_pin), wrapped, atol=1e-12)
        np.testing.assert_allclose(cont.mass_matrix(q), cont.mass_matrix(q + 2 * np.pi), atol=1e-12)
        np.testing.assert_allclose(cont.mass_matrix(q), rev.mass_matrix(q), atol=1e-12)
        np.testing.assert_allclose(
            cont.nonlinear_effects(q, v), rev.nonlinear_effects(q, v), atol=1e-12
        )
        a = rng.normal(size=2)
        tau = cont.inverse_dynamics(q, v, a)
        np.testing.assert_allclose(cont.forward_dynamics(q, v, tau), a, atol=1e-9)


def test_pinocchio_configuration_where_angles_go_names_the_conversion():
    cont = Robot.from_example_robot_data("double_pendulum_continuous")  # nq = 4, nv = 2
    q_pin = cont.to_pinocchio([0.3, -0.2])
    for call in (
        lambda: cont.mass_matrix(q_pin),
        lambda: cont.gravity(q_pin),
        lambda: cont.inverse_dynamics(q_pin, np.zeros(2), np.zeros(2)),
        lambda: cont.to_pinocchio(q_pin),
    ):
        with pytest.raises(ShapeError, match=r"nq.*from_pinocchio\(q_pin\).*to_pinocchio"):
            call()
    from ismo.contact import contact_wrench

    frame = cont.model.frames[-1].name
    for q in (q_pin, np.tile(q_pin, (3, 1))):
        with pytest.raises(ShapeError, match="from_pinocchio"):
            contact_wrench(cont, q, np.zeros((1, 2) if q.ndim == 1 else (3, 2)), frame)
    # A wrong size that is not nq gets the plain message.
    with pytest.raises(ShapeError) as info:
        cont.mass_matrix(np.zeros(3))
    assert "from_pinocchio" not in str(info.value)


def test_no_continuous_fast_path(paper_arm):
    q = np.array([0.1, 0.2, 0.3])
    np.testing.assert_array_equal(paper_arm.to_pinocchio(q), q)
    np.testing.assert_array_equal(paper_arm.from_pinocchio(q), q)


def test_model_is_not_mutated(paper_arm, rng):
    before = paper_arm.model.inertias[1].mass
    q, v = random_state(paper_arm, rng)
    paper_arm.forward_dynamics(q, v, np.ones(3))
    Robot(paper_arm.model)
    assert paper_arm.model.inertias[1].mass == before
    assert paper_arm.model.nv == 3
