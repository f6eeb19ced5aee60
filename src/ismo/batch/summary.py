"""The batch's Parquet summary: its columns, its rows, and the fleet's report.

One row per log and joint (per log, observer × delay and joint for ``sweep``; per robot
and joint for ``identify``), and one row with the error, ``joint`` empty, per failed job.
The columns and their units are :data:`COLUMNS`. Rows are sorted by ``key``, ``observer``,
``delay`` and the joint's order in the log, so two batches over the same logs give the
same table, ``run_time`` aside.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

__all__ = ["COLUMNS", "FAULT_COLUMNS", "estimate_rows", "identify_rows", "read_summary", "report"]


def _faults() -> list[tuple[str, int]]:
    from ismo.observers.faults import Fault

    return [(f"faults_{bit.name.lower()}", int(bit)) for bit in Fault if bit and bit.name]


#: The fault columns: samples with each :class:`ismo.Fault` bit set, per log.
FAULT_COLUMNS: tuple[str, ...] = (
    "faults_gap",
    "faults_reset",
    "faults_glitch",
    "faults_saturation",
    "faults_recovering",
    "faults_out_of_bounds",
)

#: The summary's columns: (name, Arrow type, meaning with unit).
COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("log", "string", "the log (path or URL, as given)"),
    ("key", "string", "its name relative to the batch's root, without suffix"),
    ("robot", "string", "the robot (the robot table's name, --robot or the URDF's stem)"),
    ("task", "string", "estimate, detect, identify or sweep"),
    ("observer", "string", "the observer that ran (estimate, detect, sweep)"),
    ("delay", "float64", "its --delay [s]; NaN: the observer's own bandwidth"),
    ("joint", "string", "the joint; empty on a failed job's row"),
    ("joint_index", "int64", "its index in the log's joint order [-]"),
    ("samples", "int64", "samples of the log [-]"),
    ("duration", "float64", "recorded time of the log [s]"),
    ("valid_share", "float64", "share of samples whose estimate is valid [-]"),
    *((name, "int64", "samples with this fault bit set [-]") for name in FAULT_COLUMNS),
    ("reference_samples", "int64", "valid samples compared with the reference [-]"),
    ("bias", "float64", "mean of estimate - reference [N m]; NaN without a reference"),
    (
        "rms",
        "float64",
        "RMS of estimate - reference without the bias [N m]; identify: the "
        "validation (else train) RMS of the fit",
    ),  # fmt: skip
    ("contacts", "int64", "contacts found in the log (detect) [-]"),
    ("threshold", "float64", "the joint's contact threshold (detect) [N m]"),
    ("output", "string", "the output file"),
    ("status", "string", "ok or failed"),
    ("error", "string", "the failure's one-line error"),
    ("warnings", "string", "the command's warnings, '; '-separated"),
    ("run_time", "float64", "wall time of the job on its worker [s]"),
    ("ismo_version", "string", "the ismo version that ran"),
    ("settings_hash", "string", "SHA-256 of the task, command options and ismo version"),
    ("input_hash", "string", "SHA-256 of the log's bytes"),
)


def estimate_rows(
    result: Any, log: Any, args: Any, comparison: Callable[..., dict[str, Any]]
) -> list[dict[str, Any]]:
    """The rows of one estimate: per joint, validity, faults and agreement with the reference.

    Args:
        result: the :class:`ismo.ObserverResult`.
        log: the :class:`ismo.Log` it was made from.
        args: the command's parsed options (``observer``, ``delay``).
        comparison: the command's comparison with the reference (``ismo.cli.comparison``).
    """
    n = len(result)
    valid = np.asarray(result.valid, dtype=bool)
    faults = np.asarray(result.faults)
    counts = {name: int(np.count_nonzero(faults & bit)) for name, bit in _faults()}
    nv = len(result.joint_names)
    if log.tau_ext is not None:
        c = comparison(result, log.tau_ext)
        bias, rms, ref_n = c["bias"], c["rms"], int(c["samples"])
    else:
        bias = rms = np.full(nv, np.nan)
        ref_n = 0
    common = {
        "observer": args.observer,
        "delay": math.nan if args.delay is None else float(args.delay),
        "samples": n,
        "duration": float(log.duration),
        "valid_share": float(np.count_nonzero(valid)) / n,
        "reference_samples": ref_n,
        **counts,
    }
    return [
        {**common, "joint": name, "joint_index": j, "bias": float(bias[j]), "rms": float(rms[j])}
        for j, name in enumerate(result.joint_names)
    ]


def identify_rows(res: Any, args: Any) -> list[dict[str, Any]]:
    """The rows of one identification: per joint, the fit's RMS [N m]."""
    rms = res.rms_validation if res.rms_validation is not None else res.rms_train
    return [
        {"joint": name, "joint_index": j, "rms": float(rms[j])}
        for j, name in enumerate(res.robot.joint_names)
    ]


def _schema() -> Any:
    import pyarrow as pa

    return pa.schema([(name, getattr(pa, kind)()) for name, kind, _ in COLUMNS])


def table(rows: Sequence[dict[str, Any]]) -> Any:
    """The summary as a ``pyarrow.Table`` of :data:`COLUMNS`, sorted."""
    import pyarrow as pa

    def order(row: dict[str, Any]) -> tuple[Any, ...]:
        delay = row.get("delay")
        return (
            row.get("key") or "",
            row.get("observer") or "",
            -1.0 if delay is None or (isinstance(delay, float) and math.isnan(delay)) else delay,
            row.get("joint_index", -1) if row.get("joint_index") is not None else -1,
        )

    ordered = sorted(rows, key=order)
    names = [c[0] for c in COLUMNS]
    data = {name: [row.get(name) for row in ordered] for name in names}
    for name, kind, _ in COLUMNS:
        if kind == "float64":
            data[name] = [math.nan if v is None else float(v) for v in data[name]]
    return pa.table(data, schema=_schema())


def write_summary(rows: Sequence[dict[str, Any]], url: str) -> Any:
    """Write the summary (Parquet, atomically) and return it as a ``pyarrow.Table``."""
    import pyarrow.parquet as pq

    from ismo.batch.files import write_atomic

    t = table(rows)
    sink = _buffer()
    pq.write_table(t, sink)
    write_atomic(url, sink.getvalue().to_pybytes())
    return t


def _buffer() -> Any:
    import pyarrow as pa

    return pa.BufferOutputStream()


def read_summary(folder: str, *, as_arrow: bool = False) -> Any:
    """Read a batch's summary (``<folder>/summary.parquet``) as a DataFrame or Arrow table.

    Raises:
        OSError: the folder has no summary (no batch finished there).
    """
    import pyarrow.parquet as pq

    from ismo.batch.files import SUMMARY_FILE, fs_of, join_url

    fs, path = fs_of(join_url(folder, SUMMARY_FILE))
    if not fs.exists(path):
        raise FileNotFoundError(
            f"{folder!r} has no {SUMMARY_FILE}; run `ismo batch TASK --logs ... --out "
            f"{folder}` first."
        )
    with fs.open(path, "rb") as f:
        t = pq.read_table(f)
    return t if as_arrow else t.to_pandas()


def fleet_table(df: Any) -> Any:
    """Per robot: logs, failed, hours, valid share, contacts per hour, mean RMS [N m]."""
    import pandas as pd

    logs = df.drop_duplicates(["key", "observer", "delay"])
    ok = logs[logs["status"] == "ok"]
    out = pd.DataFrame(
        {
            "logs": logs.groupby("robot")["key"].count(),
            "failed": logs.groupby("robot")["status"].apply(lambda s: int((s != "ok").sum())),
            "hours": ok.groupby("robot")["duration"].sum() / 3600.0,
            "valid_share": ok.groupby("robot")["valid_share"].mean(),
            "contacts_per_hour": ok.groupby("robot")["contacts"].sum()
            / (ok.groupby("robot")["duration"].sum() / 3600.0),
            "rms": df[df["status"] == "ok"].groupby("robot")["rms"].mean(),
        }
    )
    return out.fillna({"failed": 0, "logs": 0})


def report(folder: str, *, plot: str | None = None, print_fn: Callable[[str], None] = print) -> Any:
    """Print a batch's fleet table and failures, and plot the fleet.

    The figure has three panels: the valid share of every log by robot, the contacts per
    hour by robot, and each robot's residual (mean RMS against the reference [N m]) over
    its logs in order (by day where the logs' names sort by day).

    Args:
        folder: the batch's output folder.
        plot: the figure file (default ``<folder>/fleet.png``; ``""`` for none).
        print_fn: where the lines go.

    Returns:
        The per-robot table (a pandas DataFrame).
    """
    from ismo.batch.files import join_url

    df = read_summary(folder)
    fleet = fleet_table(df)
    print_fn(f"summary: {join_url(folder, 'summary.parquet')}: {len(df)} rows")
    print_fn(fleet.to_string(float_format=lambda x: f"{x:.4g}"))
    failed = df[df["status"] != "ok"]
    for _, row in failed.iterrows():
        print_fn(f"failed: {row['key']}: {row['error']}")
    if plot != "":
        path = plot or join_url(folder, "fleet.png")
        _plot_fleet(df, path)
        print_fn(f"figure: {path}")
    return fleet


def _plot_fleet(df: Any, url: str) -> None:
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ismo.batch.files import write_atomic

    ok = df[df["status"] == "ok"]
    logs = ok.drop_duplicates(["key", "observer", "delay"])
    robots = sorted(df["robot"].dropna().unique())
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    ax = axes[0]
    for i, r in enumerate(robots):
        v = logs[logs["robot"] == r]["valid_share"].to_numpy()
        ax.plot(np.full(v.shape, i) + np.linspace(-0.2, 0.2, len(v)), 100.0 * v, "o", ms=3)
    ax.set_xticks(range(len(robots)), robots, rotation=30, fontsize=8)
    ax.set_ylabel("valid share [%]")
    ax.set_title("valid share per log", fontsize=9)
    ax = axes[1]
    hours = logs.groupby("robot")["duration"].sum() / 3600.0
    per_hour = logs.groupby("robot")["contacts"].sum() / hours
    ax.bar(range(len(robots)), [float(per_hour.get(r, np.nan)) for r in robots], color="C1")
    ax.set_xticks(range(len(robots)), robots, rotation=30, fontsize=8)
    ax.set_ylabel("contacts per hour [1/h]")
    ax.set_title("contacts per hour (detect)", fontsize=9)
    ax = axes[2]
    residual = ok.groupby(["robot", "key"])["rms"].mean().reset_index()
    for r in robots:
        part = residual[residual["robot"] == r].sort_values("key")
        ax.plot(range(len(part)), part["rms"].to_numpy(), "o-", ms=3, lw=0.8, label=r)
    ax.set_xlabel("log of the robot, in name order (days)")
    ax.set_ylabel("residual: mean RMS vs reference [N m]")
    ax.set_title("residual per robot over days", fontsize=9)
    if robots:
        ax.legend(fontsize=7)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format=url.rsplit(".", 1)[-1] if "." in url else "png", dpi=110)
    plt.close(fig)
    write_atomic(url, buf.getvalue())
