"""Every code block of README.md and docs/*.md runs as written; quoted numbers are checked.

Like python-control's doc tests, the fenced blocks are extracted from the Markdown:

* ``python`` blocks run in order, one namespace per file;
* ``bash`` blocks run their ``ismo ...`` commands in-process through ``ismo.cli.main``;
  each must exit 0;
* ``text`` blocks are prose or formulas, ``{...}`` blocks are Sphinx directives;
* a block directly preceded by ``<!-- docs-test: skip: REASON -->`` is not run (a shell
  command that installs packages, say); there are few, and each gives its reason.

Everything runs in one directory standing in for a user's: ``my_robot.urdf`` (the paper
arm) and ``run.csv`` (a 1 s simulated log of it) are the files the docs name. The same
command in two files (``ismo reproduce paper``) runs once, and its ``metrics.md`` is what
the numbers of docs/reproduction.md and docs/theory.md are checked against.
"""

from __future__ import annotations

import re
import shlex
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib
import pytest

matplotlib.use("Agg")

from _helpers import doc_bound, load_script  # noqa: E402
from ismo.cli import main as ismo_main  # noqa: E402
from ismo.io.logs import write_log  # noqa: E402
from ismo.sim.scenarios import paper_scenario  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FILES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
SKIP = re.compile(r"^<!--\s*docs-test:\s*skip:\s*(?P<reason>\S.*?)\s*-->$")
#: At most this many skipped blocks in all the docs: keep them the exception.
MAX_SKIPS = 4


@dataclass(frozen=True)
class Block:
    """One fenced block: where it is, its info string, its text, why it is skipped."""

    path: Path
    line: int
    lang: str
    code: str
    skip: str | None

    def __str__(self) -> str:
        return f"{self.path.relative_to(ROOT)}:{self.line}"


def blocks(path: Path) -> list[Block]:
    """The fenced blocks of a Markdown file, in order."""
    lines = path.read_text(encoding="utf-8").splitlines()
    out: list[Block] = []
    k = 0
    while k < len(lines):
        m = re.match(r"^```(.*)$", lines[k])
        if not m:
            k += 1
            continue
        start = k
        k += 1
        body = []
        while not lines[k].startswith("```"):
            body.append(lines[k])
            k += 1
        k += 1
        before = next((ln.strip() for ln in reversed(lines[:start]) if ln.strip()), "")
        skip = SKIP.match(before)
        out.append(
            Block(path, start + 1, m[1].strip(), "\n".join(body), skip["reason"] if skip else None)
        )
    return out


ALL = [b for f in FILES for b in blocks(f)]
CODE = {"python", "bash"}


@pytest.fixture(scope="session")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A user's directory with the files the docs name: my_robot.urdf and run.csv."""
    d = tmp_path_factory.mktemp("user")
    shutil.copy(ROOT / "robots" / "paper_arm.urdf", d / "my_robot.urdf")
    sc = paper_scenario("sin", duration=1.0, onsets=(0.3,))
    sim = sc.run(substeps=2)
    write_log(
        d / "run.csv",
        sim.t,
        sim.q,
        sim.tau,
        sc.plant.joint_names,
        tau_ext=sim.tau_ext,
        v=sim.velocity,
    )
    return d


_RAN: dict[tuple[str, ...], int] = {}


def run_command(argv: list[str], where: Block | str) -> None:
    """Run one shell command of the docs in-process; the same command runs only once."""
    if argv[:3] == ["python", "-m", "ismo"]:
        argv = ["ismo", *argv[3:]]
    if not argv or argv[0] != "ismo":
        pytest.fail(
            f"{where}: {shlex.join(argv)!r} is not an `ismo` command this test can run; "
            "mark the block `<!-- docs-test: skip: REASON -->` if it cannot run here."
        )
    key = tuple(argv)
    if key not in _RAN:
        _RAN[key] = ismo_main(argv[1:])
    assert _RAN[key] == 0, f"{where}: {shlex.join(argv)} exited {_RAN[key]}"


def run_shell(block: Block) -> None:
    """Run every command of a bash block (``\\`` continuations, ``&&``, ``#`` comments)."""
    text = re.sub(r"\\\n", " ", block.code)
    for line in text.splitlines():
        words = shlex.split(line, comments=True)
        cmd: list[str] = []
        for w in [*words, "&&"]:
            if w == "&&":
                if cmd:
                    run_command(cmd, block)
                cmd = []
            else:
                cmd.append(w)


def test_every_block_is_tagged_and_skips_are_few_with_reasons() -> None:
    for b in ALL:
        assert b.lang, f"{b}: tag the block (python, bash, text, or a {{directive}})"
        assert b.lang in CODE | {"text"} or b.lang.startswith("{"), f"{b}: unknown {b.lang!r}"
        if b.skip is not None:
            assert b.lang in CODE and len(b.skip) > 20, f"{b}: a skip needs its reason"
    skipped = [b for b in ALL if b.skip is not None]
    assert len(skipped) <= MAX_SKIPS, [str(b) for b in skipped]
    assert sum(b.lang in CODE and b.skip is None for b in ALL) >= 6


@pytest.mark.parametrize(
    "path",
    [f for f in FILES if any(b.lang in CODE for b in blocks(f))],
    ids=lambda p: str(p.relative_to(ROOT)),
)
def test_code_blocks_run_as_written(
    path: Path, workdir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(workdir)
    namespace: dict[str, Any] = {"__name__": f"docs_{path.stem}"}
    for b in blocks(path):
        if b.skip is not None or b.lang not in CODE:
            continue
        if b.lang == "python":
            exec(compile(b.code, str(b), "exec"), namespace)  # noqa: S102
        else:
            run_shell(b)


# ------------------------------------------------------------------ quoted numbers
@pytest.fixture(scope="session")
def metrics(workdir: Path) -> dict[str, list[str]]:
    """The cells of each run's row of the metrics.md that ``ismo reproduce paper`` writes."""
    import os

    cwd = os.getcwd()
    os.chdir(workdir)
    try:
        run_command(["ismo", "reproduce", "paper", "--out", "out/paper"], "docs")
    finally:
        os.chdir(cwd)
    rows = (workdir / "out" / "paper" / "metrics.md").read_text(encoding="utf-8").splitlines()
    table = [_cells(r) for r in rows if r.startswith("| (")]
    return {cells[0]: cells[1:] for cells in table}


def _cells(row: str) -> list[str]:
    return [c.strip() for c in row.strip().strip("|").split("|")]


def _doc_rows(name: str, first: str) -> list[list[str]]:
    text = (ROOT / "docs" / name).read_text(encoding="utf-8")
    return [_cells(r) for r in text.splitlines() if r.startswith(f"| {first}")]


def test_reproduction_table_is_what_the_command_writes(metrics) -> None:
    rows = _doc_rows("reproduction.md", "(")
    assert [r[0] for r in rows] == list(metrics)
    for r in rows:
        assert r[1:] == metrics[r[0]][:-1], r[0]  # the doc drops the figure column
    # The prose below the table quotes the square pulse's slowest recovery.
    recoveries = [int(x.split(" at ")[0]) for x in metrics["(55) implicit"][5].split(",")]
    text = " ".join((ROOT / "docs" / "reproduction.md").read_text(encoding="utf-8").split())
    assert f"and back within {max(recoveries)} ms." in text
    # ... and the largest ‖s‖ of the implicit runs (the sine's on its own).
    s_max = max(float(c[3]) for k, c in metrics.items() if "implicit" in k)
    assert s_max < doc_bound("reproduction.md", "the implicit run stays below")
    sup = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")
    mantissa, exponent = f"{float(metrics['(52) implicit'][3]):.0e}".split("e")
    assert f"after 0.1 s ({mantissa}·10{str(int(exponent)).translate(sup)} on the sine)" in text


def test_readme_default_delay_is_measured() -> None:
    # README.md quotes the delay of the default ISMO (Table V, 1 kHz), which
    # ismo.observers.bandwidth measures on its unit joint.
    import ismo
    from ismo.observers.bandwidth import calibration_joint, half_step_delay

    obs = ismo.IntegralSlidingModeObserver(calibration_joint(), ismo.ISMOGains.paper(), dt=1e-3)
    delay = half_step_delay(obs, duration=0.1)
    text = " ".join((ROOT / "README.md").read_text(encoding="utf-8").split())
    assert f"the ISMO's default {1e3 * delay:.1f} ms is fine" in text


def _rms(cells: list[str]) -> list[float]:
    return [float(x) for x in cells[2].split(",")]


def test_theory_scheme_table_is_the_reproduction(metrics) -> None:
    imp, eul = metrics["(52) implicit"], metrics["(52) euler"]
    expected = {
        "implicit (default)": [
            f"{float(imp[1]):.3f} s",
            f"{max(_rms(imp)):.2f} % of peak",
            f"{float(imp[3]):.2g}",
        ],
        "explicit Euler (paper)": [
            f"{eul[1]} (chatters)",
            f"{min(_rms(eul)):.0f}–{max(_rms(eul)):.0f} % of peak",
            f"{float(eul[3]):.2g}",
        ],
    }
    rows = {r[0]: r[1:] for r in _doc_rows("theory.md", "") if r[0] in expected}
    assert rows == expected


def test_theory_default_filter_row_is_the_reproduction(metrics) -> None:
    imp, square = metrics["(52) implicit"], metrics["(55) implicit"]
    # The default's row of "The default, from the measurements" (disturbance feedback).
    (row,) = _doc_rows("theory.md", "**feedback, critically damped 1.5 ms (default)")
    assert row[4] == f"{float(imp[1]):.3f} s"
    assert row[3] == f"{max(_rms(imp)):.2f} %"
    assert abs(float(row[2].split()[0]) - float(imp[4])) < 0.05 * float(imp[4])  # velocity RMS
    recoveries = [int(x.split(" at ")[0]) for x in square[5].split(",")]
    assert row[5] == f"{max(recoveries)} ms"
    text = (ROOT / "docs" / "theory.md").read_text(encoding="utf-8")
    assert f"RMS {max(_rms(imp)):.2f} % against" in text


def test_theory_loop_gain_is_table_v() -> None:
    import ismo

    g = ismo.ISMOGains.paper()
    gamma2 = float(g.gamma2_vector(3)[0])
    share = g.eps_s / g.delta_u
    text = (ROOT / "docs" / "theory.md").read_text(encoding="utf-8")
    total = gamma2 + share
    quoted = f"Γ2 + ε_s/δ_u = {gamma2:.0f} + {share:.0f} = {total:.0f} 1/s"
    assert quoted in text.replace("\n", " ")
    assert f"of which Γ2 is {100 * gamma2 / total:.0f} %" in text.replace("\n", " ")


def test_theory_feedback_stability_limits_are_computed() -> None:
    # docs/theory.md, "The stability condition of the feedback loop": the continuous limits
    # on τ from the zeros of 1 + C(s) T(s) (the page's N, D, T and C) and the sampled
    # limits of ismo.observers.ismo.feedback_stability_limit, for Table V at 1 kHz.
    import math

    import numpy as np

    import ismo
    from ismo.observers.ismo import feedback_stability_limit

    g = ismo.ISMOGains.paper()
    k_s, k_e = g.rho_s / g.delta_s, g.alpha_s / g.delta_e
    l1, l2 = g.gamma1 + k_e, g.gamma2 + g.eps_s / g.delta_u
    poly = np.polynomial.Polynomial
    s = poly([0.0, 1.0])
    n = poly([k_s * l1, k_e + k_s])
    loop = s * poly([k_s, 1.0]) * poly([l1, 1.0]) + l2 * n  # s D + L2 N

    def stable(tau: float, zeta: float | None) -> bool:
        """1 + C T = 0 has its zeros in the left half-plane (C = F/(1 − F))."""
        if zeta is None:  # F = 1/(τ s + 1): C = 1/(τ s)
            char = tau * s * loop + l2 * n
        else:  # F = ω²/(s² + 2ζωs + ω²): C = ω²/(s (s + 2ζω))
            w = 1.0 / tau
            char = s * poly([2.0 * zeta * w, 1.0]) * loop + w * w * l2 * n
        return bool((char.roots().real < 0.0).all())

    def limit(zeta: float | None) -> float:
        lo, hi = 1e-5, 1e-2
        assert not stable(lo, zeta) and stable(hi, zeta)
        for _ in range(60):
            mid = math.sqrt(lo * hi)
            lo, hi = (lo, mid) if stable(mid, zeta) else (mid, hi)
        return hi

    first, butter, crit = limit(None), limit(math.sqrt(0.5)), limit(1.0)
    text = " ".join((ROOT / "docs" / "theory.md").read_text(encoding="utf-8").split())
    quartic = f"For Table V (k_s = {k_s:.0f} 1/s) the full quartic gives τ > {1e3 * first:.3f} ms"
    assert quartic in text
    assert f"against 1/k_s = {1e3 / k_s:.3f} ms" in text
    second = f"τ > {1e3 * butter:.2f} ms (Butterworth) and {1e3 * crit:.2f} ms (critically damped)"
    assert second in text
    sampled = [feedback_stability_limit(g, 1e-3, k) for k in ("butterworth", "critically_damped")]
    assert (
        f"For Table V at 1 kHz it is {1e3 * sampled[0]:.2f} ms (Butterworth) and "
        f"{1e3 * sampled[1]:.2f} ms (critically damped)" in text
    )
    # "Discretisation": the s loop's gain and why explicit Euler chatters at 1 kHz.
    assert f"k_s/δ_s ≈ {g.rho_s / g.delta_s:.0f} 1/s for Table V" in text
    assert f"dt·k_s/δ_s ≈ {1e-3 * g.rho_s / g.delta_s:.1f} > 2" in text


def test_gain_design_paper_arm_disturbance_bounds_are_computed() -> None:
    # docs/gain_design.md quotes d_O of (52)'s set ±k_dst as a polytope, a box and a ball.
    import numpy as np

    import ismo
    from ismo.design.sets import compute_disturbance_bound

    arm = ismo.Robot.paper_arm()
    k = np.array([15.0, 18.0, 12.0])  # k_dst of (52) [N m]
    sets = {
        "polytope": ismo.Polytope((tuple(k), tuple(-k))),
        "box": ismo.Box(tuple(k)),
        "ball": ismo.NormBall(float(np.linalg.norm(k))),
    }
    d = {
        name: compute_disturbance_bound(arm, disturbance_bound=s).d_max for name, s in sets.items()
    }
    text = " ".join((ROOT / "docs" / "gain_design.md").read_text(encoding="utf-8").split())
    assert f"the polytope ±k_dst: d_O = {d['polytope']:.1f}" in text
    assert f"the box gives {d['box']:.1f} and the ball of radius ‖k_dst‖ {d['ball']:.1f}" in text


def test_gain_design_panda_ball_is_the_committed_bounds() -> None:
    # docs/gain_design.md quotes d_O = r/m_o of a 30 N m ball on the Panda, with the m_o of
    # examples/gains_panda.toml (which test_examples keeps equal to a fresh design).
    import tomllib

    m_o = tomllib.loads((ROOT / "examples" / "gains_panda.toml").read_text(encoding="utf-8"))[
        "bounds"
    ]["m_min"]
    text = " ".join((ROOT / "docs" / "gain_design.md").read_text(encoding="utf-8").split())
    assert f"a 30 N m ball gives d_O = 30/m_o = {30.0 / m_o:.0f}" in text


def test_comparison_lag_floor_formula_figures_are_computed() -> None:
    # docs/comparison.md, "The lag floor on a square pulse": κ of a first-order filter, the
    # jumps of compare.py's square pulse inside its RMS window, and e_lag at the delay of
    # the table that bench_docs.py generates.
    import math

    import numpy as np

    bench = ROOT / "tests" / "benchmarks"
    compare = load_script(bench / "compare.py", "_docs_compare")
    delay = load_script(bench / "bench_docs.py", "_docs_bench_docs").LAG_FLOOR_DELAY
    sc = paper_scenario("square", duration=3.0, onsets=(compare.ONSET,))
    t0, t1 = compare.make_case("square", sc.run(substeps=1), None).window
    jumps = [x for a, b in sc.disturbance_windows for x in (a, b) if t0 <= x <= t1]
    z = np.zeros(3)
    steps = [sc.disturbance(x + 1e-9, z, z) - sc.disturbance(x - 1e-9, z, z) for x in jumps]
    mean_a2 = float(np.mean(np.square(steps)))
    kappa = 1.0 / (2.0 * math.log(2.0))
    e_lag = math.sqrt(len(jumps) * kappa * mean_a2 * delay / (t1 - t0))
    text = " ".join((ROOT / "docs" / "comparison.md").read_text(encoding="utf-8").split())
    assert f"κ = 1/(2 ln 2) ≈ {kappa:.2f}." in text
    assert f"n = {len(jumps)}, mean A² = {mean_a2:.0f} N² m²" in text
    assert f"T_w = {t1 - t0:.1f} s. At D = {1e3 * delay:.2f} ms" in text
    assert f"this gives e_lag = {e_lag:.2f} N m with the first-order κ" in text
    assert f"| at D = {1e3 * delay:.2f} ms | RMS [N m] |" in text


def test_every_generated_block_has_its_generator() -> None:
    # Figures the suite cannot recompute (real logs, long runs) are written into the docs by
    # benchmark scripts, below `<!-- generated by SCRIPT: NAME -->` markers
    # (tests/benchmarks/docblocks.py). A block must name a script that exists, writes that
    # block and takes --write-docs, so it cannot silently lose its generator; and the
    # marker logic must read the page back unchanged.
    import subprocess
    import sys

    docblocks = load_script(ROOT / "tests" / "benchmarks" / "docblocks.py", "_docs_docblocks")
    scripts: set[str] = set()
    seen: set[tuple[str, str]] = set()
    for path in FILES:
        text = path.read_text(encoding="utf-8")
        found = docblocks.markers(text)
        lines = text.split("\n")
        for k, (line, script, name) in enumerate(found):
            where = f"{path.relative_to(ROOT)}:{line}"
            source = ROOT / script
            assert source.is_file(), f"{where}: {script} does not exist"
            assert f'"{name}"' in source.read_text(encoding="utf-8"), (
                f"{where}: {script} does not write the block {name!r}"
            )
            assert (script, name) not in seen, f"{where}: a second block {name!r}"
            seen.add((script, name))
            scripts.add(script)
            # A block closes before the next marker; otherwise a table follows the marker.
            stop = found[k + 1][0] - 1 if k + 1 < len(found) else len(lines)
            after = [ln.strip() for ln in lines[line:stop]]
            if docblocks.END in after:
                body = "\n".join(lines[line : line + after.index(docblocks.END)])
                indent = len(lines[line - 1]) - len(lines[line - 1].lstrip())
                body = "\n".join(ln[indent:] for ln in body.split("\n"))
                same = docblocks.replace_block(text, script, name, body)
            else:
                table = [ln for ln in after if ln]
                assert table and table[0].startswith("|"), f"{where}: no table and no end"
                rows = []
                for ln in table[2:]:
                    if not ln.startswith("|"):
                        break
                    rows.append(ln)
                same = docblocks.replace_table(text, script, name, rows)
            assert same == text, f"{where}: the block does not read back unchanged"
    assert scripts, "no generated blocks found"
    for script in sorted(scripts):
        run = subprocess.run(
            [sys.executable, str(ROOT / script), "--help"], capture_output=True, text=True
        )
        assert run.returncode == 0, f"{script} --help: {run.stderr}"
        assert "--write-docs" in run.stdout, f"{script} --help does not offer --write-docs"


def test_gain_design_gamma2_table_is_computed() -> None:
    # docs/gain_design.md's table of c_O/m_o, c_rel_max and Γ2 from (47) against the printed
    # (35), Γ2 = (1 + margin)·(c_O/m_o)·v̂: the paper arm's bounds computed here, the
    # Panda's those of examples/gains_panda.toml (test_examples keeps it a fresh design).
    import ismo
    from ismo.design.bounds import compute_bounds
    from ismo.design.rule import design_report
    from ismo.io.config import load_bounds, load_gains, load_report

    arm = ismo.Robot.paper_arm()
    b = compute_bounds(arm)
    rep = design_report(arm, dt=1e-3, disturbance_bound=ismo.NormBall(10.0), bounds=b)
    v_hat, margin = rep.velocity_hat_bound, rep.margin
    g35 = (1 + margin) * b.c_max / b.m_min * v_hat
    text = " ".join((ROOT / "docs" / "gain_design.md").read_text(encoding="utf-8").split())
    assert margin == 0.25 and "Γ2 for v̂ (margin 0.25)" in text
    assert (
        f"| paper arm | {b.c_max / b.m_min:.2f} | {b.c_rel_max:.3g} "
        f"| {rep.gains.gamma2:.2g}/s (35: {g35:.0f}/s) |"
    ) in text
    toml = ROOT / "examples" / "gains_panda.toml"
    pb, pr = load_bounds(toml), load_report(toml)
    p35 = (1 + pr.margin) * pb.c_max / pb.m_min * pr.velocity_hat_bound
    gamma2 = float(load_gains(toml).gamma2)
    assert (
        f"| Panda, fingers locked | {pb.c_max / pb.m_min:.0f} | {pb.c_rel_max:.3g} "
        f"| {gamma2:.0f}/s (35: {p35:.0f}/s) |"
    ) in text
    assert f"(Γ2 = {p35:.0f}/s from the printed (35)" in text
    assert f"would need Γ2 ≈ {round(p35, -2):.0f}/s; with (47) it needs {gamma2:.0f}/s" in text


def test_gain_design_panda_force_error_is_the_generated_table() -> None:
    # docs/gain_design.md: with (47) the Panda's force error is under 10 % with the
    # Butterworth 2.5 ms extraction, and today's default passes more: the rows of
    # docs/theory.md's Panda table, which bench_docs.py generates.
    docblocks = load_script(ROOT / "tests" / "benchmarks" / "docblocks.py", "_docs_docblocks")
    theory = (ROOT / "docs" / "theory.md").read_text(encoding="utf-8")
    script = "tests/benchmarks/bench_docs.py"

    def table(name: str) -> dict[str, list[str]]:
        return {r[0]: r[1:] for r in docblocks.read_table(theory, script, name)}

    panda, feedback = table("panda-filters"), table("feedback-defaults")

    def pct(label: str) -> float:
        return float(panda[label][0].rstrip(" %"))

    butterworth = pct("**Butterworth, 2.5 ms (default without feedback)**")
    default = pct("**feedback, critically damped 1.5 ms (the default)**")
    text = " ".join((ROOT / "docs" / "gain_design.md").read_text(encoding="utf-8").split())
    assert "With (47) it is under 10 % with the Butterworth extraction of 2.5 ms" in text
    assert "has a shorter delay and passes more" in text
    assert butterworth < 10.0
    assert default > butterworth
    # "a shorter delay": the delays of "The default, from the measurements" (generated too).
    new = feedback["**feedback, critically damped 1.5 ms (default)**"][0]
    old = feedback["no feedback, Butterworth 2.5 ms (the previous default)"][0]
    assert float(new.split()[0]) < float(old.split()[0])
