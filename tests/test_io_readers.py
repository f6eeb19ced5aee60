"""The table reader (ismo.io.readers.read_table): Arrow's columnar CSV parser.

The reader before issue 13's speed target was ``numpy.loadtxt`` on the used columns; the
tests check that the columnar reader gives the same float64 values bit for bit on logs in
libfranka's layout, that decimal text is rounded correctly (as Python's ``float``), and
that every malformed table still gets a message naming the row, line and column.
"""

from __future__ import annotations

import decimal
from pathlib import Path

import numpy as np
import pytest

from _franka_logs import T0_MS, franka_csv
from ismo.errors import LogFormatError
from ismo.io.formats import DEFAULT_FORMAT, preset
from ismo.io.logs import read_log
from ismo.io.readers import read_table

NAMES = ("joint1", "joint2", "joint3")
HEADER = "t,q_joint1,q_joint2,q_joint3,tau_joint1,tau_joint2,tau_joint3"


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.int64)


def _hard_values(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """float64 values of every magnitude and mantissa (random bit patterns, finite)."""
    values = rng.integers(0, 2**64, size=shape, dtype=np.uint64).view(np.float64)
    return np.where(np.isfinite(values), values, 0.5)


def test_franka_layout_gives_the_numbers_of_the_previous_reader(bare, panda_run, tmp_path):
    run = panda_run
    n = len(run.t)
    ms = (T0_MS + np.arange(n)).astype(float)
    path = franka_csv(tmp_path / "f.csv", ms, run.q, run.velocity, run.tau, run.tau_ext)
    raw = read_table(path, bare.joint_names, preset("franka"))
    # numpy.loadtxt on the same columns, the reader this one replaces
    ref = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    assert ref.shape == (n, 2 + 4 * 7)
    np.testing.assert_array_equal(_bits(raw.t), _bits(ref[:, 0] * 1e-3))
    np.testing.assert_array_equal(_bits(raw.q), _bits(ref[:, 2:9]))
    np.testing.assert_array_equal(_bits(raw.v), _bits(ref[:, 9:16]))
    np.testing.assert_array_equal(_bits(raw.tau), _bits(ref[:, 16:23]))
    np.testing.assert_array_equal(_bits(raw.tau_ext), _bits(-ref[:, 23:30]))
    # and these are the simulated values, written with repr: exact round trip
    np.testing.assert_array_equal(_bits(raw.q), _bits(run.q))
    np.testing.assert_array_equal(_bits(raw.tau_ext), _bits(run.tau_ext))
    assert raw.ignored == ("success rate",)
    for a in (raw.q, raw.tau, raw.v, raw.tau_ext):
        assert a.flags.c_contiguous and a.dtype == np.float64


def test_decimal_text_is_rounded_as_python_float(rng, tmp_path):
    """repr of any float64 reads back exactly; long and halfway decimals as float() does."""
    n = 2000
    values = _hard_values(rng, (n, 6))
    texts = [[repr(float(x)) for x in row] for row in values]
    # 25 significant digits, and decimals halfway between two float64 (ties to even)
    for k in range(0, n, 7):
        texts[k][0] = f"{rng.uniform(-1e3, 1e3):.24e}"
        x = float(rng.uniform(1.0, 2.0))
        with decimal.localcontext(prec=120):
            half = decimal.Decimal(x) + decimal.Decimal(float(np.spacing(x))) / 2
        texts[k][1] = f"{x:.17g}"
        texts[k][2] = str(half)  # exactly halfway: ties to the even mantissa
        texts[k][3] = f"{x:.40f}"
    texts[0][4], texts[1][4], texts[2][4] = "5e-324", "2.2250738585072014e-308", "-0.0"
    lines = [HEADER] + [",".join([repr(k * 1e-3)] + row) for k, row in enumerate(texts)]
    path = tmp_path / "hard.csv"
    path.write_text("\n".join(lines) + "\n")
    raw = read_table(path, NAMES, DEFAULT_FORMAT)
    expected = np.array([[float(x) for x in row] for row in texts])
    np.testing.assert_array_equal(_bits(raw.q), _bits(expected[:, :3]))
    np.testing.assert_array_equal(_bits(raw.tau), _bits(expected[:, 3:]))
    assert np.signbit(raw.tau[2, 1])  # -0.0 keeps its sign


def test_whitespace_delimiter_means_any_run_of_blanks(rng, tmp_path):
    data = rng.normal(size=(50, 7))
    data[:, 0] = 1e-3 * np.arange(50)
    comma = tmp_path / "comma.csv"
    comma.write_text(HEADER + "\n" + "".join(",".join(map(repr, r)) + "\n" for r in data.tolist()))
    spaced = tmp_path / "spaced.csv"
    rows = ["  " + " \t ".join(HEADER.split(",")) + "  "]
    for k, r in enumerate(data.tolist()):
        rows.append((" " * (k % 3)) + "   ".join(map(repr, r)) + ("\t" if k % 2 else ""))
        if k == 10:
            rows.append("   \t ")  # a blank line
    spaced.write_text("\r\n".join(rows) + "\r\n")
    a = read_table(comma, NAMES, DEFAULT_FORMAT)
    b = read_table(spaced, NAMES, DEFAULT_FORMAT.replace(delimiter=" "))
    for key in ("t", "q", "tau"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    # several normalisation blocks (1 MB each): rows cut at a block boundary are whole
    big = rng.normal(size=(40_000, 7))
    big[:, 0] = 1e-3 * np.arange(big.shape[0])
    spaced.write_text(HEADER.replace(",", " ") + "\n" + "".join(
        "   ".join(map(repr, r)) + " \n" for r in big.tolist()
    ))  # fmt: skip
    assert spaced.stat().st_size > 3 * 2**20
    c = read_table(spaced, NAMES, DEFAULT_FORMAT.replace(delimiter=" "))
    np.testing.assert_array_equal(np.column_stack([c.t, c.q, c.tau]), big)


def test_unused_columns_may_hold_text(rng, tmp_path):
    path = tmp_path / "text.csv"
    rows = [HEADER + ",status,note"]
    for k in range(20):
        rows.append(f"{k * 1e-3!r},1,2,3,4,5,6,ok,{'n/a' if k % 2 else ''}")
    path.write_text("\n".join(rows) + "\n")
    raw = read_table(path, NAMES, DEFAULT_FORMAT)
    np.testing.assert_array_equal(raw.q, np.tile([1.0, 2.0, 3.0], (20, 1)))
    assert raw.ignored == ("status", "note")


def _table(rows: list[str]) -> str:
    return HEADER + "\n" + "".join(r + "\n" for r in rows)


GOOD = "0,1,2,3,4,5,6"


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        (_table([GOOD, "0.001,1,2,x,4,5,6"]), "data row 2 (line 3), column 'q_joint3': 'x' is"),
        (_table([GOOD, "0.001,1,,3,4,5,6"]), "data row 2 (line 3), column 'q_joint2': '' is"),
        (_table([GOOD, "0.001,1,2,3,NA,5,6"]), "column 'tau_joint1': 'NA' is not a number"),
        (_table([GOOD, '0.001,"1",2,3,4,5,6']), "column 'q_joint1': '\"1\"' is not a number"),
        (_table([GOOD, "0.001,1,2,3,4,5"]), "data row 2 (line 3) has 6 fields but the header"),
        (_table([GOOD, "0.001,1,2,3,4,5,6,7"]), "has 8 fields but the header has 7"),
        # blank lines are skipped, as before, but the line number counts them
        (_table([GOOD, "", "", "0.001,1,2,3,4,5,x"]), "data row 2 (line 5), column 'tau_joint3'"),
        (_table([GOOD]).replace("\n", "\r\n") + "\r\n1,2,3,4,5,6,\xff\r\n", "(line 4)"),
        (HEADER, "has a header but no data rows"),  # no line feed after the header
        (HEADER + "\n\n  \n", "has a header but no data rows"),
    ],
)
def test_malformed_rows_name_row_line_and_column(paper_arm, tmp_path, text, fragment):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(LogFormatError) as info:
        read_log(path, paper_arm)
    assert fragment in str(info.value)
    assert str(path) in str(info.value)


def test_error_deep_in_a_large_table_names_its_row(tmp_path):
    """Past Arrow's first block (1 MB) the parallel reader knows no row numbers."""
    n = 80_000
    rows = [f"{k * 1e-3!r},0.1,0.2,0.3,1.5,2.5,3.5" for k in range(n)]
    rows[74_321] = rows[74_321].replace("2.5", "2.5.1")
    path = tmp_path / "big.csv"
    path.write_text(_table(rows))
    assert path.stat().st_size > 2 * 2**20
    with pytest.raises(LogFormatError, match=r"data row 74322 \(line 74323\), column 'tau_joint2'"):
        read_table(path, NAMES, DEFAULT_FORMAT)
    spaced = tmp_path / "big.txt.csv"
    spaced.write_text(_table(rows).replace(",", "  "))
    with pytest.raises(LogFormatError, match=r"data row 74322 \(line 74323\), column 'tau_joint2'"):
        read_table(spaced, NAMES, DEFAULT_FORMAT.replace(delimiter=" "))


def test_semicolon_table_reads_with_its_delimiter(tmp_path):
    path = tmp_path / "semi.csv"
    path.write_text(_table([GOOD, "0.001,1,2,3,4,5,6"]).replace(",", ";"))
    raw = read_table(Path(path), NAMES, DEFAULT_FORMAT.replace(delimiter=";"))
    np.testing.assert_array_equal(raw.t, [0.0, 0.001])
    np.testing.assert_array_equal(raw.tau, [[4.0, 5.0, 6.0]] * 2)


def test_bytes_that_are_not_utf8_get_a_message(tmp_path):
    rows = [f"{k * 1e-3!r},1,2,3,4,5,6" for k in range(5000)]
    rows[4321] = rows[4321][:-1] + "\xb06"
    path = tmp_path / "latin1.csv"
    path.write_bytes(_table(rows).encode("latin-1"))
    # deep in the file: the parser names the field
    with pytest.raises(LogFormatError, match=r"data row 4322 \(line 4323\), column 'tau_joint3'"):
        read_table(path, NAMES, DEFAULT_FORMAT)
    # near the top too (only the header line is decoded by Python)
    path.write_bytes(_table([GOOD, rows[4321]]).encode("latin-1"))
    with pytest.raises(LogFormatError, match=r"data row 2 \(line 3\), column 'tau_joint3'"):
        read_table(path, NAMES, DEFAULT_FORMAT)
    # in the header, Python's decoder names it
    path.write_bytes(("t,q_\xb0\n" + GOOD + "\n").encode("latin-1"))
    with pytest.raises(LogFormatError, match="is not a text CSV file"):
        read_table(path, NAMES, DEFAULT_FORMAT)
