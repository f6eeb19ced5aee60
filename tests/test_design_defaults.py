"""Tests of ismo.design.defaults: the tool-frame rule, the paper arm, the design key."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import numpy as np
import pytest

from ismo import ContactForce, Friction, Robot, design_gains
from ismo.design import defaults
from ismo.design.defaults import (
    DEFAULT_CONTACT_FORCE,
    default_design,
    design_key,
    is_paper_arm,
    run_default_design,
    tool_frames,
)
from ismo.design.sets import compute_disturbance_bound, disturbance_sets
from ismo.errors import InvalidParameterError
from ismo.model.robot import robots_dir


def _link(name: str) -> str:
    return (
        f'<link name="{name}"><inertial><origin xyz="0 0 0.05" rpy="0 0 0"/>'
        '<mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" '
        'izz="0.01"/></inertial></link>'
    )


def _joint(name: str, parent: str, child: str, kind: str = "revolute", z: float = 0.1) -> str:
    limit = (
        '<axis xyz="0 1 0"/><limit lower="-2" upper="2" velocity="2" effort="50"/>'
        if kind == "revolute"
        else ""
    )
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="0 0 {z}" rpy="0 0 0"/>{limit}</joint>'
    )


@pytest.fixture(scope="module")
def branched(tmp_path_factory: pytest.TempPathFactory) -> Robot:
    """A torso with two equally deep arms and a shorter head.

    Left arm l1-l2 ends in the fixed tip ``l_tip``; the right arm r1-r2 in two fixed
    leaves at equal depth on the same wrist, ``r_tip`` and ``r_aux``; the head has one
    moving joint after the torso.
    """
    links = ["base", "torso", "l1", "l2", "l_tip", "r1", "r2", "r_tip", "r_aux", "head"]
    joints = [
        _joint("torso_joint", "base", "torso"),
        _joint("l1_joint", "torso", "l1"),
        _joint("l2_joint", "l1", "l2"),
        _joint("l_tip_joint", "l2", "l_tip", "fixed"),
        _joint("r1_joint", "torso", "r1"),
        _joint("r2_joint", "r1", "r2"),
        _joint("r_tip_joint", "r2", "r_tip", "fixed", z=0.2),
        _joint("r_aux_joint", "r2", "r_aux", "fixed", z=0.05),
        _joint("head_joint", "torso", "head"),
    ]
    text = '<robot name="branched">' + "".join(map(_link, links)) + "".join(joints) + "</robot>"
    path = tmp_path_factory.mktemp("branched") / "branched.urdf"
    path.write_text(text)
    return Robot.from_urdf(path)


def test_tool_frame_of_the_bare_panda_is_its_flange(bare: Robot) -> None:
    assert tool_frames(bare) == ("panda_link8",)


def test_tool_frame_with_hand_and_locked_fingers_is_the_tcp(panda: Robot) -> None:
    # panda_hand_tcp and both (locked) fingers are 10 joints deep behind panda_joint7:
    # one tool, the first by name; it is the frame examples/gains_panda.toml designs at.
    assert tool_frames(panda) == ("panda_hand_tcp",)


def test_a_payload_link_is_the_new_tip(bare: Robot) -> None:
    assert tool_frames(bare.with_payload("panda_link8", 1.0)) == ("payload",)


def test_tool_frame_of_the_paper_arm(paper_arm: Robot) -> None:
    assert tool_frames(paper_arm) == ("link3",)


def test_branched_robot_gets_one_tool_per_equally_deep_chain(branched: Robot) -> None:
    # Both arms are 3 moving + 1 fixed joints deep; the head only 2 moving. On the right
    # wrist r_tip and r_aux tie (same depth, same last joint r2_joint): first by name.
    assert tool_frames(branched) == ("l_tip", "r_aux")
    d = default_design(branched, 1e-3)
    assert d.sets() == (
        ContactForce(DEFAULT_CONTACT_FORCE, "l_tip"),
        ContactForce(DEFAULT_CONTACT_FORCE, "r_aux"),
    )
    assert d.describe() == "20 N contact force each at 'l_tip' and 'r_aux'"
    three = dataclasses.replace(d, frames=("a", "b", "c"))
    assert three.describe() == "20 N contact force each at 'a', 'b' and 'c'"


def test_talos_arms_are_its_two_tools() -> None:
    talos = Robot.from_example_robot_data("talos")
    assert tool_frames(talos) == (
        "gripper_left_motor_double_link",
        "gripper_right_motor_double_link",
    )


def test_model_without_urdf_uses_the_farthest_body_frame_of_the_deepest_joints(
    panda: Robot, bare: Robot, branched: Robot
) -> None:
    assert tool_frames(Robot(panda.model)) == ("panda_hand_tcp",)
    assert tool_frames(Robot(bare.model)) == ("panda_link8",)
    # Without the URDF, r_tip (0.2 m from r2_joint) beats r_aux (0.05 m).
    assert tool_frames(Robot(branched.model)) == ("l_tip", "r_tip")


def test_contacts_at_several_frames_add_up(branched: Robot) -> None:
    left, right = ContactForce(20.0, "l_tip"), ContactForce(20.0, "r_aux")
    assert disturbance_sets(branched.nv, disturbance_bound=[left, right]) == (left, right)
    kw = {"samples": 64, "seed": 0, "refine": False}
    both = compute_disturbance_bound(branched, disturbance_bound=[left, right], **kw).d_max
    one = [
        compute_disturbance_bound(branched, disturbance_bound=s, **kw).d_max for s in (left, right)
    ]
    assert max(one) < both <= sum(one) * (1 + 1e-12)


def test_paper_arm_is_recognised_by_its_model_not_its_file_name(
    paper_arm: Robot, tmp_path: Path
) -> None:
    assert is_paper_arm(paper_arm)
    copy = tmp_path / "my_robot.urdf"
    shutil.copy(robots_dir() / "paper_arm.urdf", copy)
    assert is_paper_arm(Robot.from_urdf(copy))
    assert not is_paper_arm(paper_arm.with_payload("link3", 0.1))
    edited = tmp_path / "paper_arm.urdf"  # the shipped name, another model
    edited.write_text(copy.read_text().replace('<mass value="2.0"/>', '<mass value="2.5"/>', 1))
    assert copy.read_text() != edited.read_text()
    assert not is_paper_arm(Robot.from_urdf(edited))
    d = default_design(paper_arm, 1e-3)
    assert d.table_v and d.frames == () and d.describe() == "Table V of the paper"
    with pytest.raises(InvalidParameterError, match="Table V"):
        run_default_design(paper_arm, d)


def test_design_key_follows_what_determines_the_design(bare: Robot, panda: Robot) -> None:
    base = default_design(bare, 1e-3)
    assert base.frames == ("panda_link8",) and len(base.key) == 64
    assert base.samples == defaults.DEFAULT_GAIN_SAMPLES and base.seed == 0
    # The same model loaded again: the same key.
    again = panda.without_subtree("panda_hand")
    assert again is not bare and default_design(again, 1e-3).key == base.key
    # Another dt, a payload, other sampling, another force: other keys.
    keys = {
        base.key,
        default_design(bare, 2e-3).key,
        default_design(bare.with_payload("panda_link7", 0.5), 1e-3).key,
        design_key(bare, dt=1e-3, frames=base.frames, contact_force=20.0, samples=65, seed=0),
        design_key(bare, dt=1e-3, frames=base.frames, contact_force=20.0, samples=64, seed=1),
        design_key(bare, dt=1e-3, frames=base.frames, contact_force=30.0, samples=64, seed=0),
        design_key(bare, dt=1e-3, frames=("panda_link7",), contact_force=20.0, samples=64, seed=0),
    }
    assert len(keys) == 7
    # A robust tick's jitter is rounded away (4 significant digits); 0.1 % is not.
    assert default_design(bare, 1.0000018e-3).key == base.key
    assert default_design(bare, 1.0000018e-3).dt == 1e-3
    assert default_design(bare, 1.001e-3).key != base.key


def test_design_key_follows_the_design_code(bare: Robot, monkeypatch: pytest.MonkeyPatch) -> None:
    base = default_design(bare, 1e-3).key
    monkeypatch.setattr(defaults, "_design_code", lambda: "another rule")
    assert default_design(bare, 1e-3).key != base


def test_friction_is_not_in_the_key_because_it_does_not_change_the_design(
    paper_arm: Robot,
) -> None:
    arm = paper_arm.with_payload("link3", 0.2)  # not the paper arm: designed
    rubbing = arm.with_friction(Friction(np.array([0.3, 0.2, 0.1]), np.array([1.0, 0.5, 0.2])))
    d, d_f = default_design(arm, 1e-3), default_design(rubbing, 1e-3)
    assert d.key == d_f.key
    assert run_default_design(arm, d).gains == run_default_design(rubbing, d_f).gains


def test_the_default_design_is_design_gains_with_a_contact_at_the_tool(paper_arm: Robot) -> None:
    arm = paper_arm.with_payload("link3", 0.2)
    d = default_design(arm, 2e-3)
    assert not d.table_v and d.frames == ("payload",) and d.dt == 2e-3
    assert run_default_design(arm, d).gains == design_gains(
        arm,
        dt=2e-3,
        contact_force_bound=DEFAULT_CONTACT_FORCE,
        contact_frame="payload",
        samples=defaults.DEFAULT_GAIN_SAMPLES,
        seed=0,
    )


@pytest.mark.parametrize("dt", [0.0, -1e-3, float("nan"), float("inf")])
def test_default_design_refuses_a_bad_dt(bare: Robot, dt: float) -> None:
    with pytest.raises(InvalidParameterError, match="dt"):
        default_design(bare, dt)
