"""Robot.without_subtree and Robot.with_payload against URDFs edited by hand."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import ismo
from ismo.errors import InvalidParameterError, UnknownFrameError, UnsupportedModelError

LINK = """  <link name="{name}">
    <inertial><origin xyz="{com}" rpy="0 0 0"/><mass value="{m}"/>
      <inertia ixx="{i}" ixy="{o}" ixz="0" iyy="{i}" iyz="{o}" izz="{j}"/></inertial>
  </link>
"""
JOINT = """  <joint name="{name}" type="{kind}">
    <parent link="{parent}"/><child link="{child}"/>
    <origin xyz="{xyz}" rpy="0.1 0 0.2"/><axis xyz="{axis}"/>
    <limit lower="-2" upper="2" velocity="3" effort="50"/>
  </joint>
"""


def _arm(tool: bool, payload: bool = False) -> str:
    parts = ['<?xml version="1.0"?>\n<robot name="arm">\n', '  <link name="base"/>\n']
    for k, (m, com) in enumerate(((2.0, "0 0 0.2"), (1.5, "0.1 0 0.15"), (0.8, "0 0.05 0.1"))):
        parts.append(LINK.format(name=f"l{k + 1}", com=com, m=m, i=0.02, j=0.01, o=0.001))
        parent = "base" if k == 0 else f"l{k}"
        axis = "0 0 1" if k != 1 else "0 1 0"
        parts.append(
            JOINT.format(
                name=f"j{k + 1}",
                kind="revolute",
                parent=parent,
                child=f"l{k + 1}",
                xyz="0 0 0.3",
                axis=axis,
            )
        )
    if tool:  # a hand on l3 with one moving finger
        parts.append(LINK.format(name="hand", com="0 0 0.05", m=0.7, i=0.003, j=0.002, o=1.5e-4))
        parts.append(
            JOINT.format(
                name="hand_joint",
                kind="fixed",
                parent="l3",
                child="hand",
                xyz="0 0 0.1",
                axis="0 0 1",
            )
        )
        parts.append(LINK.format(name="finger", com="0 0.01 0.02", m=0.05, i=1e-4, j=5e-5, o=5e-06))
        parts.append(
            JOINT.format(
                name="finger_joint",
                kind="prismatic",
                parent="hand",
                child="finger",
                xyz="0 0 0.05",
                axis="0 1 0",
            )
        )
    if payload:
        parts.append(
            '  <link name="load">\n    <inertial><origin xyz="0.01 -0.02 0.03" rpy="0 0 0"/>'
            '<mass value="1.25"/>\n      <inertia ixx="0.004" ixy="0.0005" ixz="-0.0002" '
            'iyy="0.003" iyz="0.0001" izz="0.002"/></inertial>\n  </link>\n'
            '  <joint name="load_joint" type="fixed"><parent link="l3"/><child link="load"/>'
            '<origin xyz="0 0 0" rpy="0 0 0"/></joint>\n'
        )
    parts.append("</robot>\n")
    return "".join(parts)


@pytest.fixture()
def urdfs(tmp_path: Path) -> dict[str, Path]:
    out = {}
    for name, kw in (
        ("tool", {"tool": True}),
        ("bare", {"tool": False}),
        ("load", {"tool": False, "payload": True}),
    ):
        out[name] = tmp_path / f"{name}.urdf"
        out[name].write_text(_arm(**kw))
    return out


def _same_dynamics(a: ismo.Robot, b: ismo.Robot) -> None:
    assert a.joint_names == b.joint_names
    rng = np.random.default_rng(0)
    for _ in range(5):
        q, v = rng.uniform(-1.5, 1.5, a.nv), rng.normal(size=a.nv)
        np.testing.assert_allclose(a.mass_matrix(q), b.mass_matrix(q), rtol=0, atol=1e-12)
        np.testing.assert_allclose(
            a.coriolis_matrix(q, v), b.coriolis_matrix(q, v), rtol=0, atol=1e-12
        )
        np.testing.assert_allclose(a.gravity(q), b.gravity(q), rtol=0, atol=1e-12)


def test_without_subtree_equals_the_hand_edited_urdf(urdfs):
    tool = ismo.Robot.from_urdf(urdfs["tool"])
    bare = tool.without_subtree("hand")
    assert tool.nv == 4 and bare.nv == 3  # the finger joint went with the hand
    _same_dynamics(bare, ismo.Robot.from_urdf(urdfs["bare"]))
    assert tool.nv == 4  # the original is not modified
    # locked fingers are dropped from the locked set with the subtree
    locked = ismo.Robot.from_urdf(urdfs["tool"], locked_joints=["finger_joint"])
    _same_dynamics(locked.without_subtree("hand"), ismo.Robot.from_urdf(urdfs["bare"]))


def test_with_payload_equals_the_hand_edited_urdf(urdfs):
    bare = ismo.Robot.from_urdf(urdfs["bare"])
    inertia = [[0.004, 0.0005, -0.0002], [0.0005, 0.003, 0.0001], [-0.0002, 0.0001, 0.002]]
    loaded = bare.with_payload("l3", 1.25, com=[0.01, -0.02, 0.03], inertia=inertia)
    _same_dynamics(loaded, ismo.Robot.from_urdf(urdfs["load"]))
    six = bare.with_payload(
        "l3", 1.25, com=[0.01, -0.02, 0.03], inertia=[0.004, 0.0005, -0.0002, 0.003, 0.0001, 0.002]
    )
    _same_dynamics(six, loaded)
    # the payload on top of a removed tool, and friction kept for the joints that remain
    fr = ismo.Friction(np.array([0.1, 0.2, 0.3, 0.4]), np.array([1.0, 2.0, 3.0, 4.0]))
    tool = ismo.Robot.from_urdf(urdfs["tool"]).with_friction(fr)
    bare2 = tool.without_subtree("hand")
    np.testing.assert_array_equal(bare2.friction.viscous, [0.1, 0.2, 0.3])
    point = bare.with_payload("l3", 2.0)
    q = np.array([0.3, -0.4, 0.5])
    assert not np.allclose(point.gravity(q), bare.gravity(q))


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"mass": -0.5}, "must be > 0"),
        ({"mass": 0.0}, "must be > 0"),
        ({"mass": 1.0, "com": [0, 0]}, "3 finite numbers"),
        ({"mass": 1.0, "inertia": np.diag([1e-3, -1e-3, 1e-3])}, "not positive definite"),
        ({"mass": 1.0, "inertia": [[1e-3, 1e-4, 0], [0, 1e-3, 0], [0, 0, 1e-3]]}, "symmetric"),
    ],
)
def test_bad_payloads_are_refused(urdfs, kw, match):
    bare = ismo.Robot.from_urdf(urdfs["bare"])
    with pytest.raises(InvalidParameterError, match=match):
        bare.with_payload("l3", **kw)


def test_unknown_links_and_the_root_are_refused(urdfs):
    tool = ismo.Robot.from_urdf(urdfs["tool"])
    with pytest.raises(UnknownFrameError, match="'gripper'.*'hand'"):
        tool.without_subtree("gripper")
    with pytest.raises(UnknownFrameError, match="'flange'"):
        tool.with_payload("flange", 1.0)
    with pytest.raises(UnsupportedModelError, match="root link"):
        tool.without_subtree("base")
    plain = ismo.Robot(tool.model)
    with pytest.raises(UnsupportedModelError, match="Robot.from_urdf"):
        plain.without_subtree("hand")


def test_floating_base_example_robot_is_fixed_at_its_root():
    so = ismo.Robot.from_example_robot_data("so101")
    assert so.nv == 6
    with pytest.raises(UnsupportedModelError, match="fixed_base=True"):
        ismo.Robot.from_example_robot_data("so101", fixed_base=False)
