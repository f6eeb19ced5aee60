"""Error paths: every failure raises an IsmoError subclass with a helpful message."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

import ismo
from ismo import (
    InvalidParameterError,
    IsmoError,
    NonFiniteError,
    ObserverDivergedError,
    Robot,
    ShapeError,
    UnknownJointError,
    UnknownRobotError,
    UnsupportedModelError,
    URDFError,
    URDFNotFoundError,
)
from ismo._validation import as_samples, as_vector, positive_diagonal, positive_scalar

INERTIAL = (
    '<inertial><mass value="1"/>'
    '<inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial>'
)

FLOATING_URDF = f"""<?xml version="1.0"?>
<robot name="flyer">
  <link name="world"/>
  <link name="body">{INERTIAL}</link>
  <joint name="free_joint" type="floating">
    <parent link="world"/><child link="body"/>
  </joint>
</robot>
"""


def test_all_errors_are_ismo_errors():
    names = [n for n in ismo.__all__ if n.endswith("Error")]
    assert len(names) >= 13
    for name in names:
        assert issubclass(getattr(ismo, name), IsmoError)
        assert getattr(ismo, name).__doc__


def test_builtin_bases():
    assert issubclass(URDFNotFoundError, FileNotFoundError)
    assert issubclass(URDFNotFoundError, URDFError)
    assert issubclass(URDFError, ValueError)
    assert issubclass(ObserverDivergedError, RuntimeError)
    assert issubclass(ismo.MissingDependencyError, ImportError)
    assert ObserverDivergedError("diverged at step 7", step=7).step == 7


def test_missing_urdf(tmp_path):
    path = tmp_path / "does_not_exist.urdf"
    with pytest.raises(URDFNotFoundError) as info:
        Robot.from_urdf(path)
    assert isinstance(info.value, FileNotFoundError)
    assert isinstance(info.value, IsmoError)
    assert str(path) in str(info.value)


def test_malformed_xml(tmp_path):
    path = tmp_path / "broken.urdf"
    path.write_text('<robot name="x"><link name="a"></robot>')
    with pytest.raises(URDFError) as info:
        Robot.from_urdf(path)
    assert "broken.urdf" in str(info.value)
    assert "XML" in str(info.value)


def test_not_a_robot(tmp_path):
    path = tmp_path / "other.urdf"
    path.write_text("<sdf/>")
    with pytest.raises(URDFError, match="other.urdf"):
        Robot.from_urdf(path)


def test_floating_base_refused(tmp_path):
    path = tmp_path / "flyer.urdf"
    path.write_text(FLOATING_URDF)
    with pytest.raises(UnsupportedModelError, match="free_joint"):
        Robot.from_urdf(path)


def test_free_flyer_model_refused():
    import pinocchio as pin

    model = pin.buildSampleModelHumanoidRandom()
    with pytest.raises(UnsupportedModelError) as info:
        Robot(model, source="humanoid")
    assert "JointModelFreeFlyer" in str(info.value)


def test_unknown_locked_joint(paper_arm):
    with pytest.raises(UnknownJointError) as info:
        Robot.from_urdf(ismo.model.robot.robots_dir() / "paper_arm.urdf", locked_joints=("elbow",))
    msg = str(info.value)
    assert "'elbow'" in msg and "'joint1'" in msg and "'joint3'" in msg
    assert info.value.joint == "elbow"
    assert info.value.valid == paper_arm.joint_names


def test_unknown_example_robot():
    with pytest.raises(UnknownRobotError) as info:
        Robot.from_example_robot_data("no_such_robot")
    assert isinstance(info.value, ValueError)
    assert "panda" in str(info.value) or "valid names" in str(info.value)


@pytest.mark.parametrize(
    "method, args",
    [
        ("mass_matrix", (np.zeros(2),)),
        ("gravity", (np.zeros((3, 1)),)),
        ("coriolis_matrix", (np.zeros(3), np.zeros(4))),
        ("forward_dynamics", (np.zeros(3), np.zeros(3), np.zeros(2))),
        ("to_pinocchio", (np.zeros(4),)),
    ],
)
def test_wrong_vector_length(paper_arm, method, args):
    with pytest.raises(ShapeError, match=r"\(3,\)") as info:
        getattr(paper_arm, method)(*args)
    assert info.value.expected == (3,)


def test_nan_input(paper_arm):
    with pytest.raises(NonFiniteError, match="'v'") as info:
        paper_arm.coriolis_matrix(np.zeros(3), [0.0, np.nan, 0.0])
    assert info.value.index == 1
    with pytest.raises(NonFiniteError, match="'q'"):
        paper_arm.mass_matrix([np.inf, 0.0, 0.0])


def test_validation_helpers():
    np.testing.assert_array_equal(as_vector("x", [1, 2], 2), [1.0, 2.0])
    with pytest.raises(ShapeError, match="'x'"):
        as_vector("x", "abc", 2)
    s = as_samples("q", np.arange(4.0), 1)
    assert s.shape == (4, 1)
    with pytest.raises(ShapeError):
        as_samples("q", np.zeros((0, 3)), 3)
    with pytest.raises(ShapeError):
        as_samples("q", np.zeros(4), 3)
    bad = np.zeros((5, 3))
    bad[3, 2] = np.nan
    with pytest.raises(NonFiniteError, match="sample 3") as info:
        as_samples("q", bad, 3)
    assert info.value.index == (3, 2)
    assert positive_scalar("dt", 1e-3) == 1e-3
    for value in (0.0, -1.0, np.nan, np.inf, [1.0, 2.0], "x"):
        with pytest.raises(InvalidParameterError, match="'dt'"):
            positive_scalar("dt", value)
    np.testing.assert_array_equal(positive_diagonal("G", 112.0, 3), [112.0] * 3)
    with pytest.raises(InvalidParameterError, match="entry 1"):
        positive_diagonal("G", [1.0, 0.0, 2.0], 3)
    with pytest.raises(ShapeError):
        positive_diagonal("G", [1.0, 2.0], 3)


def test_unknown_friction_keyword():
    with pytest.raises(InvalidParameterError, match="friction"):
        Robot.from_urdf(ismo.model.robot.robots_dir() / "paper_arm.urdf", friction="sdf")  # type: ignore[arg-type]


def test_invalid_parameter_carries_name_and_value():
    with pytest.raises(InvalidParameterError, match="'dt' must be finite and > 0") as info:
        positive_scalar("dt", -1e-3)
    assert (info.value.name, info.value.value) == ("dt", -1e-3)
    with pytest.raises(InvalidParameterError) as info:
        ismo.ISMOGains.paper().replace(gamma1=True)
    assert (info.value.name, info.value.value) == ("gamma1", True)
    with pytest.raises(InvalidParameterError) as info:
        ismo.compute_bounds(Robot.paper_arm(), samples=0)
    assert (info.value.name, info.value.value) == ("samples", 0)
    assert InvalidParameterError("plain message").name is None  # the fields are optional


def test_unknown_joint_and_frame_share_one_base(paper_arm):
    with pytest.raises(ismo.UnknownNameError) as info:
        Robot.from_urdf(ismo.model.robot.robots_dir() / "paper_arm.urdf", locked_joints=("x",))
    err = info.value
    assert isinstance(err, UnknownJointError)
    assert (err.kind, err.name, err.joint, err.valid) == ("joint", "x", "x", paper_arm.joint_names)
    frame = ismo.UnknownFrameError("tcp", ("a", "b"), source="arm")
    assert isinstance(frame, ismo.UnknownNameError) and not isinstance(frame, UnknownJointError)
    assert (frame.kind, frame.name, frame.frame, frame.source) == ("frame", "tcp", "tcp", "arm")
    # The messages are the ones the two classes gave before they shared a base.
    assert str(frame) == "Unknown frame 'tcp' of arm; valid frame names are: 'a', 'b'."
    assert str(UnknownJointError("j", ())) == "Unknown joint 'j'; valid joint names are: (none)."


SRC = Path(__file__).resolve().parents[1] / "src" / "ismo"

#: The errors whose data fields are optional in their signature, and the keywords every
#: raise site in src/ismo must fill all the same (errors.py: "InvalidParameterError carries
#: name= and value=", the model or file an unknown name was looked up in).
REQUIRED_KEYWORDS = {
    "InvalidParameterError": ("name", "value"),
    "UnknownNameError": ("source",),
    "UnknownJointError": ("source",),
    "UnknownFrameError": ("source",),
}


def _error_calls(cls: str) -> list[tuple[str, int, ast.Call]]:
    """Every call of ``cls(...)`` (or ``x.cls(...)``) in src/ismo, with file and line."""
    out = []
    for path in sorted(SRC.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call):
                func = node.func
                name = func.id if isinstance(func, ast.Name) else getattr(func, "attr", None)
                if name == cls:
                    out.append((str(path.relative_to(SRC.parent)), node.lineno, node))
    return sorted(out, key=lambda c: (c[0], c[1]))


def test_every_raise_site_fills_the_error_data():
    missing = []
    for cls, required in REQUIRED_KEYWORDS.items():
        for where, line, call in _error_calls(cls):
            given = {  # name=None says nothing; value=None is a missing parameter's value
                k.arg
                for k in call.keywords
                if k.arg == "value"
                or not (isinstance(k.value, ast.Constant) and k.value.value is None)
            }
            lacking = [k for k in required if k not in given]
            if lacking:
                missing.append(
                    f"{where}:{line}: {cls}(...) without {'=, '.join(lacking)}= (or with name=None)"
                )
    assert len(_error_calls("InvalidParameterError")) > 100  # the scan sees the package
    assert not missing, f"{len(missing)} raise sites leave the error's data empty:\n" + "\n".join(
        missing
    )


def test_gain_condition_error_sites_pass_the_violated_inequalities():
    calls = _error_calls("GainConditionError")
    assert calls
    for where, line, call in calls:
        assert len(call.args) >= 2 or "violated" in {k.arg for k in call.keywords}, (
            f"{where}:{line}: GainConditionError(...) without the violated inequalities"
        )


def test_representative_errors_carry_name_and_value(paper_arm, tmp_path):
    from ismo.detection import detection_metrics
    from ismo.plotting import check_figure_path
    from ismo.sim.mujoco_plant import Push
    from ismo.sim.scenarios import waveform
    from ismo.sim.sensors import GaussianNoise, SampleDelay

    cases = [
        (lambda: GaussianNoise(std=-1.0), "std", -1.0),
        (lambda: GaussianNoise(std=True), "std", True),  # a boolean is not a number
        (lambda: SampleDelay(samples=-2), "samples", -2),
        (lambda: Push(start=0.0, duration=0.1, force=(1.0, 0.0, 0.0), ramp=0.2), "ramp", 0.2),
        (lambda: ismo.DetectorSettings(np.ones(3), hold_time=-0.5), "hold_time", -0.5),
        (lambda: detection_metrics([], [], tolerance=-1.0), "tolerance", -1.0),
        (lambda: waveform("saw", 0.5), "kind", "saw"),
        (lambda: paper_arm.with_payload("link3", -2.0), "mass", -2.0),
        (lambda: paper_arm.with_payload("link3", 1.0, com=(0.0, 0.1)), "com", (0.0, 0.1)),
        (lambda: ismo.make_observer("momentum", paper_arm), "dt", None),
        (lambda: ismo.make_observer("momentum", paper_arm, dt=1e-3, gainz=5.0), "gainz", 5.0),
        (lambda: ismo.ISMOGains.paper().replace(rho=3.0), "rho", 3.0),
        (lambda: check_figure_path(tmp_path / "x", what="--plot"), "--plot", tmp_path / "x"),
        (lambda: check_figure_path(tmp_path / "x"), "path", tmp_path / "x"),
    ]
    for call, name, value in cases:
        with pytest.raises(InvalidParameterError) as info:
            call()
        assert (info.value.name, info.value.value) == (name, value), str(info.value)


def test_unknown_keyword_error_names_the_keyword_and_its_value(paper_arm):
    with pytest.raises(ismo.UnknownKeywordError, match="design_gains") as info:
        ismo.design_gains(paper_arm, dt=1e-3, disturbance_bound=5.0, sampels=10)
    assert (info.value.name, info.value.value, info.value.unknown) == ("sampels", 10, ("sampels",))
    err = ismo.UnknownKeywordError("f", ["a", "b"], ["c"])
    assert (err.name, err.value) == ("a", None)  # without the values, the name alone


def test_errors_of_settings_and_logs_carry_name_and_value(paper_arm):
    from ismo.identification.excite import ExcitationSettings
    from ismo.io.formats import LogFormat

    cases = [
        (lambda: ismo.FaultSettings(recovery_time=-1.0), "recovery_time", -1.0),
        (lambda: ismo.FaultSettings(check_units=1), "check_units", 1),
        (lambda: ismo.ISMOSettings(discretization="rk4"), "discretization", "rk4"),
        (lambda: ismo.IdentificationSettings(torque_hold=1), "torque_hold", 1),
        (lambda: ExcitationSettings(position_fraction=2.0), "position_fraction", 2.0),
        (lambda: LogFormat(name="x", time="t", q="q{i}", tau="tau{i}", time_unit="min"),
         "time_unit", "min"),
        (lambda: ismo.IntegralSlidingModeObserver(paper_arm, "paper", 1e-3), "gains", "paper"),
    ]  # fmt: skip
    for call, name, value in cases:
        with pytest.raises(InvalidParameterError) as info:
            call()
        assert (info.value.name, info.value.value) == (name, value), str(info.value)
