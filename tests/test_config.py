"""Tests of ismo.io.config: TOML save/load of gains, bounds and design reports."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

import ismo
from ismo import ConfigError, ISMOGains, Robot
from ismo.design.bounds import compute_bounds
from ismo.design.rule import design_report
from ismo.io.config import (
    dumps,
    load_bounds,
    load_gains,
    load_report,
    save_bounds,
    save_gains,
    save_report,
)
from ismo.sim.scenarios import PAPER_K_DST

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_dumps_round_trips_through_tomllib(rng: np.random.Generator) -> None:
    data = {
        "a": 0.1,
        "b": [float(x) for x in rng.normal(size=5)],
        "c": 'quote " and \\ backslash\nnewline',
        "d": True,
        "e": 3,
        "f": math.inf,
        "t": {"x": [[1.0, 2.0], [3.0, 4.0]], "inner": {"y": -0.0}},
        "arr": [{"k": 1.5}, {"k": 2.5}],
    }
    back = tomllib.loads(dumps(data))
    assert back == data


def test_gains_round_trip_exactly(tmp_path: Path, rng: np.random.Generator) -> None:
    g = ISMOGains.paper().replace(
        gamma1=tuple(float(x) for x in rng.uniform(1, 100, 3)), eps_s=float(rng.uniform(1, 300))
    )
    p = save_gains(g, tmp_path / "g.toml")
    assert load_gains(p) == g
    assert load_gains(save_gains(ISMOGains.paper(), tmp_path / "p.toml")) == ISMOGains.paper()


def test_bounds_and_report_round_trip_exactly(tmp_path: Path, paper_arm: Robot) -> None:
    b = compute_bounds(paper_arm, samples=64)
    assert load_bounds(save_bounds(b, tmp_path / "b.toml")) == b
    rep = design_report(
        paper_arm,
        dt=1e-3,
        disturbance_bound=ismo.Polytope(np.vstack([PAPER_K_DST, -PAPER_K_DST])),
        bounds=b,
        samples=64,
        quantization=1e-2,
    )
    back = load_report(save_report(rep, tmp_path / "r.toml"))
    assert back == rep
    assert back.notes and back.inequalities == rep.inequalities
    # A report file also holds loadable gains and bounds.
    assert load_gains(tmp_path / "r.toml") == rep.gains
    assert load_bounds(tmp_path / "r.toml") == b


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "bad.toml"
    p.write_text(text, encoding="utf-8")
    return p


GOOD = (
    'format = "ismo"\nversion = 1\n[gains]\nalpha_s = 10.0\nrho_s = 240.0\neps_s = 190.0\n'
    "gamma1 = 112.0\ngamma2 = 175.0\ndelta_e = 0.2\ndelta_s = 0.1\ndelta_u = 0.3\n"
)


def test_refuses_unknown_missing_and_non_positive(tmp_path: Path) -> None:
    assert load_gains(_write(tmp_path, GOOD)) == ISMOGains.paper()
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['gamma3'\]"):
        load_gains(_write(tmp_path, GOOD + "gamma3 = 1.0\n"))
    with pytest.raises(ConfigError, match=r"missing key\(s\) \['eps_s'\]"):
        load_gains(_write(tmp_path, GOOD.replace("eps_s = 190.0\n", "")))
    with pytest.raises(ConfigError, match="rho_s"):
        load_gains(_write(tmp_path, GOOD.replace("rho_s = 240.0", "rho_s = -1.0")))
    with pytest.raises(ConfigError, match="alpha_s"):
        load_gains(_write(tmp_path, GOOD.replace("alpha_s = 10.0", "alpha_s = 0.0")))
    with pytest.raises(ConfigError, match="top-level"):
        load_gains(_write(tmp_path, GOOD.replace("version = 1\n", "version = 1\nextra = 2\n")))
    with pytest.raises(ConfigError, match="format"):
        load_gains(_write(tmp_path, GOOD.replace('"ismo"', '"other"')))
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_gains(_write(tmp_path, "format = \n"))
    with pytest.raises(ConfigError, match="does not exist"):
        load_gains(tmp_path / "missing.toml")
    with pytest.raises(ConfigError, match=r"no \[bounds\]"):
        load_bounds(_write(tmp_path, GOOD))
    with pytest.raises(ConfigError, match="must be a number"):
        load_gains(_write(tmp_path, GOOD.replace("rho_s = 240.0", 'rho_s = "240"')))


def test_shipped_examples_load(paper_arm: Robot) -> None:
    assert load_gains(EXAMPLES / "gains_paper.toml") == ISMOGains.paper()
    rep = load_report(EXAMPLES / "gains_panda.toml")
    assert rep.violated == ()
    assert rep.bounds.nv == 7
    assert load_gains(EXAMPLES / "gains_panda.toml") == rep.gains
