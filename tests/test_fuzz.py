"""Property-based fuzzing (hypothesis): estimate, update, log readers, TOML and URDF loaders.

Property: every outcome is either a valid result (finite arrays of the documented shapes)
or an :class:`ismo.IsmoError`; never a raw numpy/Pinocchio exception, a hang or NaN.

The number of examples per test is ``ISMO_FUZZ_EXAMPLES`` (default 25), so the suite stays
fast, and the examples are derandomized (the same every run) unless ``ISMO_FUZZ_RANDOM=1``;
``tests/benchmarks/fuzz_long.py`` runs the same properties with many more, randomly.
"""

from __future__ import annotations

import math
import os
import re
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import ismo
from ismo import IsmoError
from ismo.io.config import load_gains, save_gains
from ismo.io.logs import ResampledLogWarning, read_log
from ismo.model.robot import robots_dir

N_EXAMPLES = int(os.environ.get("ISMO_FUZZ_EXAMPLES", "25"))
FUZZ = settings(
    max_examples=N_EXAMPLES,
    deadline=None,
    # the suite is seeded (same examples every run); the nightly fuzz explores
    derandomize=os.environ.get("ISMO_FUZZ_RANDOM", "") != "1",
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    database=None,  # no example database written into the checkout
)
NV = 3
NAMES = ("joint1", "joint2", "joint3")

_ROBOT: ismo.Robot | None = None
_OBS: ismo.IntegralSlidingModeObserver | None = None


def robot() -> ismo.Robot:
    global _ROBOT
    if _ROBOT is None:
        _ROBOT = ismo.Robot.paper_arm()
    return _ROBOT


def observer() -> ismo.IntegralSlidingModeObserver:
    global _OBS
    if _OBS is None:
        _OBS = ismo.IntegralSlidingModeObserver(robot(), ismo.ISMOGains.paper(), 1e-3)
    return _OBS


# ------------------------------------------------------------------ strategies
#: Mostly plausible values, some extreme, some non-finite.
values = st.one_of(
    st.floats(-3.0, 3.0),
    st.floats(-100.0, 100.0),
    st.floats(allow_nan=True, allow_infinity=True),
)


@st.composite
def sample_arrays(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray]:
    """(q, τ): usually (N, 3) each, sometimes a wrong shape, length or dtype."""
    n = draw(st.integers(0, 12))
    shape_q = draw(st.sampled_from([(n, NV), (n, NV), (n, NV), (n, NV + 1), (n,), (n, NV, 1)]))
    shape_tau = draw(st.sampled_from([shape_q, (n, NV), (max(n - 1, 0), NV), (n, NV - 1)]))
    q = draw(hnp.arrays(np.float64, shape_q, elements=values))
    tau = draw(hnp.arrays(np.float64, shape_tau, elements=values))
    # a smooth trajectory half of the time: the interesting (non-error) path
    if draw(st.booleans()) and shape_q == (n, NV) and n:
        q = np.cumsum(np.clip(np.nan_to_num(q), -1, 1) * 1e-3, axis=0)
    return q, tau


def check_result(res: ismo.ObserverResult, n: int) -> None:
    assert res.t.shape == (n,)
    assert res.valid.shape == (n,) and res.valid.dtype == bool
    for arr in (res.velocity, res.tau_ext, res.sliding):
        assert arr.shape == (n, NV)
        assert np.all(np.isfinite(arr))
    assert np.all(np.isfinite(res.t))


# ------------------------------------------------------------------ observer
@FUZZ
@given(sample_arrays())
def test_fuzz_estimate(arrays: tuple[np.ndarray, np.ndarray]) -> None:
    q, tau = arrays
    try:
        res = observer().estimate(q, tau)
    except IsmoError as exc:
        event(f"refused: {type(exc).__name__}")
        return
    event("valid result")
    check_result(res, q.shape[0])


@FUZZ
@given(
    st.lists(
        st.tuples(
            hnp.arrays(
                np.float64,
                st.sampled_from([(NV,), (NV,), (NV,), (NV + 1,), (1, NV)]),
                elements=values,
            ),
            hnp.arrays(np.float64, st.sampled_from([(NV,), (NV,), (NV - 1,)]), elements=values),
            st.booleans(),
        ),
        min_size=1,
        max_size=30,
    ),
    hnp.arrays(np.float64, (NV,), elements=st.floats(-3, 3)),
)
def test_fuzz_update(steps: list[tuple[np.ndarray, np.ndarray, bool]], q0: np.ndarray) -> None:
    obs = observer()
    obs.reset(q0)
    q_prev = q0.copy()
    for q, tau, smooth in steps:
        if smooth and q.shape == (NV,):
            q = q_prev + 1e-3 * np.clip(np.nan_to_num(q), -1, 1)
        try:
            step = obs.update(q, tau)
        except IsmoError as exc:
            event(f"a step refused: {type(exc).__name__}")
            try:
                obs.reset(q_prev)  # streaming recovers with reset()
            except IsmoError as exc_reset:  # a q_prev far outside the limits (degrees?)
                event(f"reset refused: {type(exc_reset).__name__}")
                obs.reset(q0)
                q_prev = q0.copy()
            continue
        event("a valid step")
        q_prev = np.array(q, dtype=float)
        for arr in (step.velocity, step.tau_ext, step.sliding):
            assert arr.shape == (NV,)
            assert np.all(np.isfinite(arr))
        assert isinstance(step.valid, bool)


@FUZZ
@given(
    st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-5, 5), st.text()),
    st.dictionaries(
        st.sampled_from(
            ["alpha_s", "rho_s", "eps_s", "gamma1", "gamma2", "delta_e", "delta_s", "delta_u"]
        ),
        st.one_of(
            st.floats(allow_nan=True, allow_infinity=True),
            st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4),
            st.integers(-10, 10**400),
            st.text(max_size=3),
            st.none(),
        ),
        max_size=3,
    ),
)
def test_fuzz_gains_and_observer_settings(dt: object, changes: dict[str, object]) -> None:
    try:
        gains = ismo.ISMOGains.paper().replace(**changes)
    except IsmoError:
        return
    try:
        obs = ismo.IntegralSlidingModeObserver(robot(), gains, dt)  # type: ignore[arg-type]
    except IsmoError:
        return
    assert obs.dt > 0 and math.isfinite(obs.dt)
    assert obs.substeps >= 1


def test_absurd_dt_is_an_ismo_error() -> None:
    with pytest.raises(IsmoError, match="substeps"):
        ismo.IntegralSlidingModeObserver(robot(), ismo.ISMOGains.paper(), 1e307)


def test_stiff_gains_are_refused_not_looped() -> None:
    stiff = ismo.ISMOGains.paper().replace(eps_s=1e12, delta_u=1e-6)
    with pytest.raises(ismo.InvalidParameterError, match="too stiff"):
        ismo.IntegralSlidingModeObserver(robot(), stiff, 1e-3)


# ------------------------------------------------------------------ log readers
COLUMNS = (
    ["t"]
    + [f"q_{n}" for n in NAMES]
    + [f"tau_{n}" for n in NAMES]
    + [f"tau_ext_{n}" for n in NAMES]
    + ["extra", "", "q_elbow", "t"]
)
cell = st.one_of(
    st.floats(-1.0, 1.0).map(repr),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["", "nan", "inf", "1e999", "x", " 1 ", "0x10", "1,2", '"3"']),
    st.text(max_size=4),
)


@st.composite
def csv_texts(draw: st.DrawFn) -> str:
    """A CSV log: a valid header and rows most of the time, damaged in random ways."""
    header = list(COLUMNS[:7])
    if draw(st.integers(0, 4)) == 0:
        header = draw(st.lists(st.sampled_from(COLUMNS), min_size=0, max_size=12))
    n = draw(st.integers(0, 30))
    dt = draw(st.sampled_from([1e-3, 1e-3, 1e-3, 2e-3, 0.0, -1e-3, 1e300]))
    rows = []
    for k in range(n):
        row = []
        for h in header:
            if h == "t":
                row.append(repr(k * dt))
            elif h.startswith("q_"):
                row.append(repr(0.1 + 1e-3 * k))
            else:
                row.append(repr(0.5))
        rows.append(row)
    if rows and "t" in header and draw(st.integers(0, 4)) == 0:  # a gap, maybe a huge one
        i = draw(st.integers(0, len(rows) - 1))
        gap = draw(st.sampled_from([0.05, 1.0, 1e4, 1e12, 1e308]))
        for r in rows[i:]:
            r[header.index("t")] = repr(float(r[header.index("t")] or 0) + gap)
    for _ in range(draw(st.sampled_from([0, 0, 1, 2, 4]))):  # damage some cells
        if rows and header:
            i = draw(st.integers(0, len(rows) - 1))
            j = draw(st.integers(0, len(header) - 1))
            rows[i][j] = draw(cell)
    if rows and draw(st.integers(0, 5)) == 0:
        rows[draw(st.integers(0, len(rows) - 1))].append("1")  # a ragged row
    if rows and draw(st.integers(0, 5)) == 0:  # shuffle or repeat timestamps
        rows.insert(draw(st.integers(0, len(rows))), list(rows[0]))
    text = "\n".join(",".join(r) for r in [header, *rows]) + "\n"
    if draw(st.integers(0, 8)) == 0:
        text = text[: draw(st.integers(0, len(text)))]
    return text


def check_log(log: ismo.Log) -> None:
    n = len(log)
    assert n >= 2
    assert log.t.shape == (n,)
    assert log.q.shape == log.tau.shape == (n, NV)
    assert np.all(np.isfinite(log.q)) and np.all(np.isfinite(log.tau))
    assert np.all(np.isfinite(log.t))
    assert math.isfinite(log.dt) and log.dt > 0
    assert np.all(np.diff(log.t) > 0)


def read_quietly(path: Path, allow_gaps: bool) -> ismo.Log:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ResampledLogWarning)
        return read_log(path, robot(), allow_gaps=allow_gaps)


@FUZZ
@given(csv_texts(), st.booleans(), st.booleans())
def test_fuzz_read_csv(text: str, allow_gaps: bool, as_bytes: bool) -> None:
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "log.csv"
        if as_bytes:
            path.write_bytes(text.encode("utf-8", errors="surrogatepass")[:200] + b"\xff\x00")
        else:
            path.write_text(text, encoding="utf-8", errors="surrogatepass")
        try:
            log = read_quietly(path, allow_gaps)
        except IsmoError as exc:
            event(f"refused: {type(exc).__name__}")
            return
        event("valid result")
        check_log(log)


npz_keys = st.sampled_from(["t", "q", "tau", "tau_ext", "v", "joint_names", "other"])
npz_values = st.one_of(
    hnp.arrays(
        st.sampled_from([np.float64, np.float32, np.int64, np.bool_, np.complex128]),
        hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=6),
        elements=None,
    ),
    st.just(np.array(list(NAMES))),
    st.just(np.array(["joint1", "x", "joint3"])),
    st.lists(st.text(max_size=3), max_size=3).map(lambda x: np.array(x, dtype=str)),
)


@st.composite
def npz_dicts(draw: st.DrawFn) -> dict[str, np.ndarray]:
    """An NPZ log: valid arrays most of the time, with keys replaced by random arrays."""
    n = draw(st.integers(0, 20))
    arrays: dict[str, np.ndarray] = {
        "t": 1e-3 * np.arange(n),
        "q": 0.1 + 1e-3 * np.arange(n * NV, dtype=float).reshape(n, NV),
        "tau": np.full((n, NV), 0.5),
        "joint_names": np.array(list(NAMES)),
    }
    if draw(st.integers(0, 2)):
        for key, value in draw(st.dictionaries(npz_keys, npz_values, max_size=2)).items():
            arrays[key] = value
    if draw(st.integers(0, 3)) == 0:
        for key in draw(st.lists(npz_keys, max_size=2)):
            arrays.pop(key, None)
    return arrays


@FUZZ
@given(npz_dicts(), st.booleans(), st.one_of(st.just(-1), st.integers(-1, 400)))
def test_fuzz_read_npz(arrays: dict[str, np.ndarray], allow_gaps: bool, cut: int) -> None:
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "log.npz"
        np.savez(path, **arrays)  # type: ignore[arg-type]
        if cut >= 0:  # truncate the archive
            path.write_bytes(path.read_bytes()[:cut])
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", np.exceptions.ComplexWarning)
                log = read_quietly(path, allow_gaps)
        except IsmoError as exc:
            event(f"refused: {type(exc).__name__}")
            return
        event("valid result")
        check_log(log)


# ------------------------------------------------------------------ TOML loader
toml_value = st.one_of(
    st.floats(0.01, 1000.0).map(repr),
    st.lists(st.floats(0.01, 1000.0).map(repr), min_size=1, max_size=4).map(
        lambda x: "[" + ", ".join(x) + "]"
    ),
    st.floats(allow_nan=True, allow_infinity=True).map(
        lambda x: (
            "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf") if math.isinf(x) else repr(x)
        )
    ),
    st.integers(-(10**30), 10**400).map(str),
    st.sampled_from(
        [
            '"190"',
            "true",
            "[]",
            "[1.0, 2.0, 3.0]",
            "[1.0, -2.0]",
            '["a"]',
            "[[1.0], [2.0]]",
            "[true, 1.0]",
            "{ a = 1 }",
            "1979-05-27",
            "0x10",
            "1_000.0",
            "+inf",
            "",
            "[1.0, nan, 3.0]",
        ]
    ),
)


@st.composite
def toml_texts(draw: st.DrawFn) -> str:
    """A gains file from save_gains, with values, keys and lines replaced or cut."""
    lines = save_gains_text().splitlines()
    for _ in range(draw(st.sampled_from([0, 1, 1, 2, 3]))):
        i = draw(st.integers(0, len(lines) - 1))
        op = draw(st.integers(0, 4))
        if op == 0 and "=" in lines[i]:
            lines[i] = lines[i].split("=")[0] + "= " + draw(toml_value)
        elif op == 1:
            lines.insert(i, f"{draw(st.sampled_from(['rho', 'alpha_s', 'x', 'gains']))} = 1.0")
        elif op == 2:
            del lines[i]
        elif op == 3:
            lines[i] = draw(st.text(max_size=12))
        else:
            lines.insert(i, draw(st.sampled_from(["[gains]", "[bounds]", "[[gains]]", "[x]"])))
    text = "\n".join(lines) + "\n"
    if draw(st.integers(0, 8)) == 0:
        text = text[: draw(st.integers(0, len(text)))]
    return text


_GAINS_TEXT: list[str] = []


def save_gains_text() -> str:
    if not _GAINS_TEXT:
        with tempfile.TemporaryDirectory() as d:
            _GAINS_TEXT.append(save_gains(ismo.ISMOGains.paper(), Path(d) / "g.toml").read_text())
    return _GAINS_TEXT[0]


@FUZZ
@given(toml_texts(), st.integers(0, 3).map(lambda i: i == 0))
def test_fuzz_load_gains(text: str, garble: bool) -> None:
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "gains.toml"
        data = text.encode("utf-8", errors="surrogatepass")
        path.write_bytes(data + b"\xff\xfe" if garble else data)
        try:
            gains = load_gains(path)
        except IsmoError as exc:
            event(f"refused: {type(exc).__name__}")
            return
        event("valid result")
        for name in ("alpha_s", "rho_s", "eps_s"):
            value = getattr(gains, name)
            assert math.isfinite(value) and value > 0
        for name in ("gamma1", "gamma2"):
            vec = np.atleast_1d(np.asarray(getattr(gains, name), dtype=float))
            assert vec.size >= 1 and np.all(np.isfinite(vec)) and np.all(vec > 0)


# ------------------------------------------------------------------ URDF loader
urdf_value = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["", "0", "-1", "0 0 0", "1 2", "a", "1e999", "nan", "0 0 1", "  3 "]),
    st.text(max_size=4),
)


@st.composite
def urdf_texts(draw: st.DrawFn) -> str:
    """The paper arm's URDF with attribute values, joint types or elements replaced."""
    text = (Path(robots_dir()) / "paper_arm.urdf").read_text()
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.integers(0, 3))
        attrs = re.findall(r'(\w+)="([^"]*)"', text)
        if op == 0 and attrs:  # an attribute value
            name, old = attrs[draw(st.integers(0, len(attrs) - 1))]
            text = text.replace(f'{name}="{old}"', f'{name}="{draw(urdf_value)}"', 1)
        elif op == 1:  # a joint type
            kind = draw(
                st.sampled_from(
                    ["fixed", "floating", "planar", "continuous", "prismatic", "spherical", ""]
                )
            )
            text = text.replace('type="revolute"', f'type="{kind}"', 1)
        elif op == 2:  # drop an element
            tag = draw(
                st.sampled_from(
                    ["<inertial>", "<mass", "<inertia ", "<limit", "<axis", "<parent", "<child"]
                )
            )
            i = text.find(tag)
            if i >= 0:
                j = text.find(">", i)
                text = (
                    text[:i] + text[j + 1 :]
                    if tag != "<inertial>"
                    else text.replace(
                        text[i : text.find("</inertial>", i) + len("</inertial>")], "", 1
                    )
                )
        else:  # cut the file
            text = text[: draw(st.integers(0, len(text)))]
    return text


@FUZZ
@given(urdf_texts())
def test_fuzz_urdf(text: str) -> None:
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "arm.urdf"
        path.write_text(text, encoding="utf-8", errors="surrogatepass")
        try:
            arm = ismo.Robot.from_urdf(path)
        except IsmoError as exc:
            event(f"refused: {type(exc).__name__}")
            return
        event("valid result")
        m = arm.mass_matrix(np.zeros(arm.nv))
        assert np.all(np.isfinite(m))
        assert np.linalg.eigvalsh(m).min() > 0
        acc = arm.forward_dynamics(np.zeros(arm.nv), np.zeros(arm.nv), np.ones(arm.nv))
        assert np.all(np.isfinite(acc))


def test_unedited_gains_file_loads() -> None:
    # the fuzzers above start from this text; it must be a valid file
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "g.toml"
        path.write_text(save_gains_text())
        assert load_gains(path) == ismo.ISMOGains.paper()


@pytest.mark.parametrize("n", [2, 5])
def test_fuzz_baseline_valid_csv_reads(n: int) -> None:
    # the fuzzers' undamaged CSV is a valid log (so the properties reach the success path)
    text = (
        "t,"
        + ",".join(COLUMNS[1:7])
        + "\n"
        + "\n".join(f"{k * 1e-3!r}," + ",".join(["0.1"] * 3 + ["0.5"] * 3) for k in range(n))
    )
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "log.csv"
        path.write_text(text + "\n")
        check_log(read_quietly(path, False))
