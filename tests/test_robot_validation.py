"""Bad URDFs and models: refused with an IsmoError naming the file, the element and the fix."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from ismo import IsmoError, Robot, UnknownJointError, UnsupportedModelError, URDFError
from ismo.errors import InertiaError, InvalidParameterError, URDFNotFoundError

GOOD_INERTIAL = (
    '<inertial><mass value="1"/>'
    '<inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial>'
)
LIMIT = '<limit lower="-1" upper="1" effort="10" velocity="2"/>'


def two_link(
    link1: str = GOOD_INERTIAL,
    link2: str = GOOD_INERTIAL,
    *,
    j2: str = "revolute",
    axis2: str = "0 0 1",
    extra: str = "",
) -> str:
    return f"""<?xml version="1.0"?>
<robot name="two">
  <link name="base"/>
  <link name="upper">{link1}</link>
  <link name="lower">{link2}</link>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper"/><axis xyz="0 0 1"/>{LIMIT}
  </joint>
  <joint name="elbow" type="{j2}">
    <parent link="upper"/><child link="lower"/><origin xyz="0.5 0 0"/>
    <axis xyz="{axis2}"/>{LIMIT}
  </joint>{extra}
</robot>
"""


def inertial(
    mass: str = "1",
    ixx: str = "0.1",
    iyy: str = "0.1",
    izz: str = "0.1",
    ixy: str = "0",
    ixz: str = "0",
    iyz: str = "0",
    origin: str = "",
) -> str:
    return (
        f'<inertial>{origin}<mass value="{mass}"/><inertia ixx="{ixx}" iyy="{iyy}" '
        f'izz="{izz}" ixy="{ixy}" ixz="{ixz}" iyz="{iyz}"/></inertial>'
    )


def write(tmp_path: Path, text: str, name: str = "robot.urdf") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_good_two_link_loads_and_has_positive_definite_mass_matrix(tmp_path, rng):
    robot = Robot.from_urdf(write(tmp_path, two_link()))
    assert robot.joint_names == ("shoulder", "elbow")
    for _ in range(5):
        m = robot.mass_matrix(rng.uniform(-1, 1, 2))
        assert np.linalg.eigvalsh(m).min() > 0


@pytest.mark.parametrize(
    ("urdf", "error", "fragments"),
    [
        # a link without inertia on a moving joint: the elbow moves nothing
        (two_link(link2=""), InertiaError, ["'elbow'", "'lower'", "no mass", "<inertial>"]),
        # zero mass on the only moving body
        (
            two_link(link2=inertial(mass="0", ixx="0", iyy="0", izz="0")),
            InertiaError,
            ["'elbow'", "'lower'", "no mass"],
        ),
        # zero mass with rotational inertia: impossible
        (two_link(link2=inertial(mass="0")), InertiaError, ["'lower'", "zero mass"]),
        (two_link(link2=inertial(mass="-2")), InertiaError, ["'lower'", "negative mass", "-2.0"]),
        (
            two_link(link1=inertial(ixx="-0.1")),
            InertiaError,
            ["'upper'", "not positive semi-definite"],
        ),
        (
            two_link(link1=inertial(ixy="0.5")),
            InertiaError,
            ["'upper'", "not positive semi-definite"],
        ),
        (
            two_link(link1=inertial(ixx="0.1", iyy="0.1", izz="0.5")),
            InertiaError,
            ["'upper'", "triangle inequality", "0.5"],
        ),
        # numbers urdfdom would silently drop (leaving the link massless)
        (two_link(link2=inertial(mass="abc")), URDFError, ["'lower'", "mass value", "'abc'"]),
        (two_link(link2=inertial(mass="nan")), URDFError, ["'lower'", "'nan'"]),
        (two_link(link2=inertial(izz="inf")), URDFError, ["'lower'", "izz", "'inf'"]),
        (
            two_link(
                link2='<inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1"/></inertial>'
            ),
            URDFError,
            ["'lower'", "'ixy'", "all six"],
        ),
        (
            two_link(link2='<inertial><mass value="1"/></inertial>'),
            URDFError,
            ["'lower'", "no <inertia>"],
        ),
        (
            two_link(link2=inertial(origin='<origin xyz="a 0 0"/>')),
            URDFError,
            ["'lower'", "origin xyz", "'a 0 0'"],
        ),
        (two_link(link2=GOOD_INERTIAL * 2), URDFError, ["'lower'", "2 <inertial>"]),
        (two_link(axis2="0 0 0"), URDFError, ["'elbow'", "zero axis"]),
        # errors only urdfdom sees: its reason (printed on stderr by C++) is in the message
        (two_link(j2="wobbly"), URDFError, ["elbow", "wobbly"]),
        (two_link().replace(LIMIT, "", 1), URDFError, ["shoulder", "does not specify limits"]),
        ('<robot name="empty"/>', URDFError, ["No link"]),
    ],
    ids=[
        "link-without-inertia",
        "zero-mass-subtree",
        "zero-mass-with-inertia",
        "negative-mass",
        "negative-moment",
        "indefinite-products",
        "triangle",
        "mass-not-a-number",
        "mass-nan",
        "inertia-inf",
        "missing-attribute",
        "missing-inertia",
        "bad-origin",
        "two-inertials",
        "zero-axis",
        "unknown-joint-type",
        "missing-limit",
        "no-links",
    ],
)
def test_bad_urdf_is_refused_with_its_reason(tmp_path, urdf, error, fragments):
    path = write(tmp_path, urdf, "bad_robot.urdf")
    with pytest.raises(error) as info:
        Robot.from_urdf(path)
    assert isinstance(info.value, IsmoError)
    assert isinstance(info.value, ValueError)
    msg = str(info.value)
    assert "bad_robot.urdf" in msg
    for fragment in fragments:
        assert fragment in msg, msg


def test_inertia_errors_offer_the_opt_out_and_it_works(tmp_path):
    path = write(tmp_path, two_link(link1=inertial(ixx="0.1", iyy="0.1", izz="0.3")))
    with pytest.raises(InertiaError, match="check_inertia=False"):
        Robot.from_urdf(path)
    robot = Robot.from_urdf(path, check_inertia=False)
    assert robot.nv == 2
    # the opt-out never lets unreadable numbers through: they would silently vanish
    bad = write(tmp_path, two_link(link2=inertial(mass="x")), "nan.urdf")
    with pytest.raises(URDFError, match="mass value"):
        Robot.from_urdf(bad, check_inertia=False)


def test_point_mass_off_axis_is_accepted_but_on_axis_is_singular(tmp_path):
    point = inertial(ixx="0", iyy="0", izz="0", origin='<origin xyz="0.3 0 0"/>')
    robot = Robot.from_urdf(write(tmp_path, two_link(link2=point)))
    m = robot.mass_matrix(np.zeros(2))
    # elbow entry is m r² of the point mass
    assert m[1, 1] == pytest.approx(1.0 * 0.3**2)
    on_axis = inertial(ixx="0", iyy="0", izz="0")
    with pytest.raises(InertiaError) as info:
        Robot.from_urdf(write(tmp_path, two_link(link2=on_axis), "axis.urdf"))
    assert "'elbow'" in str(info.value)
    assert "not positive definite" in str(info.value)


def test_shipped_model_that_breaks_triangle_inequality():
    with pytest.raises(InertiaError, match="triangle inequality") as info:
        Robot.from_example_robot_data("allegro_right_hand")
    robot = Robot.from_example_robot_data("allegro_right_hand", check_inertia=False)
    assert robot.nv == 16
    # docs/reliability.md: "the Allegro hand breaks the triangle inequality by ~20 %", the
    # shortfall (I3 − I1 − I2) / I3 of the link the check refuses
    found = re.search(r"\(([0-9.e+-]+) < ([0-9.e+-]+)\)", str(info.value))
    assert found is not None
    shortfall = 1.0 - float(found[1]) / float(found[2])
    page = Path(__file__).resolve().parents[1] / "docs" / "reliability.md"
    text = " ".join(page.read_text(encoding="utf-8").split())
    m = re.search(r"breaks the triangle inequality by ~(\d+) %", text)
    assert m is not None
    assert round(100 * shortfall, -1) == float(m[1]), shortfall


def test_missing_file_names_path(tmp_path):
    path = tmp_path / "nowhere" / "arm.urdf"
    with pytest.raises(URDFNotFoundError, match="arm.urdf"):
        Robot.from_urdf(path)


def test_directory_is_not_reported_as_missing(tmp_path):
    # A directory exists: the message must say it is one and ask for the .urdf file in it.
    with pytest.raises(URDFNotFoundError) as info:
        Robot.from_urdf(tmp_path)
    msg = str(info.value)
    assert isinstance(info.value, FileNotFoundError) and isinstance(info.value, IsmoError)
    assert str(tmp_path) in msg and "is a directory" in msg and ".urdf file" in msg
    assert "does not exist" not in msg
    write(tmp_path, two_link(), "arm.urdf")
    with pytest.raises(URDFNotFoundError) as info:
        Robot.from_urdf(tmp_path)
    msg = str(info.value)
    assert "is a directory" in msg and repr(str(tmp_path / "arm.urdf")) in msg
    assert "does not exist" not in msg
    assert Robot.from_urdf(tmp_path / "arm.urdf").nv == 2


def test_missing_file_still_says_it_does_not_exist(tmp_path):
    with pytest.raises(URDFNotFoundError, match="does not exist"):
        Robot.from_urdf(tmp_path / "arm.urdf")


def test_malformed_xml_names_file_and_line(tmp_path):
    path = write(tmp_path, two_link()[:-20], "cut.urdf")
    with pytest.raises(URDFError) as info:
        Robot.from_urdf(path)
    assert "cut.urdf" in str(info.value)
    assert "line" in str(info.value)


def test_floating_base_is_refused_in_urdf_and_model(tmp_path):
    extra = (
        '<link name="world"/><joint name="free" type="floating"><parent link="world"/>'
        '<child link="base"/></joint>'
    )
    with pytest.raises(UnsupportedModelError, match="'free'.*fixed base"):
        Robot.from_urdf(write(tmp_path, two_link(extra=extra)))
    model = pin.buildModelFromUrdf(
        str(write(tmp_path, two_link(), "ok.urdf")), pin.JointModelFreeFlyer()
    )
    with pytest.raises(UnsupportedModelError, match="JointModelFreeFlyer"):
        Robot(model, source="flying two-link")


def test_locked_joint_checks(tmp_path):
    path = write(
        tmp_path,
        two_link(
            extra='<link name="tool"/><joint name="flange" type="fixed">'
            '<parent link="lower"/><child link="tool"/></joint>'
        ),
    )
    with pytest.raises(UnknownJointError) as info:
        Robot.from_urdf(path, locked_joints=("wrist",))
    assert "'wrist'" in str(info.value)
    assert "'shoulder', 'elbow'" in str(info.value)
    with pytest.raises(UnknownJointError, match="fixed joint"):
        Robot.from_urdf(path, locked_joints=("flange",))
    with pytest.raises(InvalidParameterError, match="more than once"):
        Robot.from_urdf(path, locked_joints=("elbow", "elbow"))
    with pytest.raises(InvalidParameterError, match="joint names"):
        Robot.from_urdf(path, locked_joints=(3,))  # type: ignore[arg-type]
    with pytest.raises(UnsupportedModelError, match="no moving joint"):
        Robot.from_urdf(path, locked_joints=("shoulder", "elbow"))
    one = Robot.from_urdf(path, locked_joints="elbow")
    assert one.joint_names == ("shoulder",)


def test_model_checks_apply_to_pinocchio_models_too(tmp_path):
    model = pin.buildModelFromUrdf(str(write(tmp_path, two_link())))
    bad = pin.Model(model)
    bad.inertias[2] = pin.Inertia(-1.0, np.zeros(3), np.eye(3) * 0.1)
    with pytest.raises(InertiaError, match="'elbow'.*negative mass"):
        Robot(bad, source="edited model")
    massless = pin.Model(model)
    massless.inertias[2] = pin.Inertia.Zero()
    with pytest.raises(InertiaError, match="'elbow' moves link 'lower'"):
        Robot(massless, source="edited model")
    assert Robot(massless, source="edited", check_inertia=False).nv == 2
    # the original was not touched
    assert model.inertias[2].mass == 1.0


def test_good_robots_still_load(paper_arm, panda):
    assert paper_arm.nv == 3
    assert panda.nv == 7
    assert Robot.from_example_robot_data("ur5").nv == 6
