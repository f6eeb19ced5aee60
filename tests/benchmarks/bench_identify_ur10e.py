"""The UR10e part of ``bench_identify.py`` (issue 23): the authors' split and protocol.

Data: the public logs of ``shamilmamedov/dynamic_calibration`` (never committed): the
folder ``DIR`` holds ``dataset_ur10e/``, ``UR10E_parameters.txt`` and
``URe/urdf/ur10e.urdf``. Each figure is printed beside its target:

* the authors' published model (``pi_rgd`` in their per-link order
  [Ixx Ixy Ixz Iyy Iyz Izz, m·c, m] about the link frame, ``pi_drvs`` as rotor inertia,
  ``pi_frcn`` as viscous, Coulomb (hard sign), offset per joint), evaluated with
  :func:`ismo.identification.validation.validate` in the ``"raw"`` protocol of
  ``filterData.m`` / ``validate_dynamic_params.m`` (5th-order Butterworth at 0.15 of
  Nyquist forward and backward, q̈ by central differences filtered again, unfiltered
  K·i): its RMS per joint, which the issue quotes;
* ``ismo identify`` at its defaults on ``identification_data/ur-20_02_10-30sec_12harm``
  samples 635–3510 (read with ``--preset ur10e``: τ = K·i with the authors' K), validated
  on ``validation_data/ur-20_01_17-ptp_10_points`` samples 700–4200 in that protocol and
  in ismo's 5 Hz band;
* the drive gains from ``ur-20_02_19_14harm50sec`` (195–4966) and its loaded twin
  (308–5071, 2.805 kg), against the authors' ``drvGains``;
* the payload mass on the loaded run (``payload_frame="tool0"``) with its uncertainty,
  after a model fitted on the unloaded run, and an ordinary least-squares payload fit on
  the authors' own model for comparison;
* the wall time of ``identify`` on the 50 s log ``ur-20_02_12-50sec_12harm``.
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

import ismo
from ismo.identification.drive_gains import estimate_drive_gains
from ismo.identification.identify import _payload_map, prepare_data
from ismo.identification.regressor import joint_torque_regressor
from ismo.identification.validation import raw_cutoff, validate

#: The authors' validation RMS per joint [N m] as the issue quotes it (raw protocol).
AUTHORS_RMS = (2.34, 4.08, 1.78, 0.53, 0.58, 1.39)
ESTIMATION = ("identification_data/ur-20_02_10-30sec_12harm.csv", 635, 3510)
VALIDATION = ("validation_data/ur-20_01_17-ptp_10_points.csv", 700, 4200)
UNLOADED = ("identification_data/ur-20_02_19_14harm50sec.csv", 195, 4966)
LOADED = ("identification_data/ur-20_02_19_14harm50secLoad.csv", 308, 5071)
LONG = "identification_data/ur-20_02_12-50sec_12harm.csv"
PAYLOAD_MASS = 2.805  # [kg]


def parameters(path: Path) -> dict[str, np.ndarray]:
    """The vectors of ``UR10E_parameters.txt`` (``name = [ ... ]`` lines)."""
    out = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        if "=" in line and "[" in line:
            key, value = line.split("=", 1)
            out[key.strip()] = np.array([float(x) for x in value.strip().strip("[]").split()])
    return out


def authors_model(robot: ismo.Robot, p: dict[str, np.ndarray]) -> ismo.Robot:
    """The published model on ``robot``'s kinematics: inertials, rotor inertia, friction."""
    model = pin.Model(robot.model)
    for b in range(robot.nv):
        ixx, ixy, ixz, iyy, iyz, izz, hx, hy, hz, m = p["pi_rgd"][10 * b : 10 * b + 10]
        model.inertias[b + 1] = pin.Inertia.FromDynamicParameters(
            np.array([m, hx, hy, hz, ixx, ixy, iyy, ixz, iyz, izz])
        )
    fr = p["pi_frcn"].reshape(robot.nv, 3)
    friction = ismo.Friction(fr[:, 0], fr[:, 1], offset=fr[:, 2])  # hard sign, as theirs
    out = ismo.Robot(model, joint_limits=robot.joint_limits, friction=friction,
                     source="authors", check_inertia=False)  # fmt: skip
    return out.with_armature(p["pi_drvs"])


def _read(root: Path, robot: ismo.Robot, name: str, rows: tuple[int, int] | None = None,
          currents: bool = False) -> Any:  # fmt: skip
    fmt = ismo.io.formats.preset("ur10e")
    if currents:
        fmt = fmt.replace(tau_scale=1.0)
    log = ismo.read_log(root / "dataset_ur10e" / name, robot, format=fmt, resample=False)
    return log if rows is None else log.rows(*rows)


def _per(x: np.ndarray, digits: int = 2) -> str:
    return " ".join(f"{v:.{digits}f}" for v in x) + f" ({x.mean():.{digits + 1}f})"


def run(root: Path, row: Any) -> dict[str, Any]:
    """Measure and print the UR10e rows; return the figures."""
    robot = ismo.Robot.from_urdf(root / "URe" / "urdf" / "ur10e.urdf")
    p = parameters(root / "UR10E_parameters.txt")
    figures: dict[str, Any] = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est = _read(root, robot, ESTIMATION[0], ESTIMATION[1:])
        val = _read(root, robot, VALIDATION[0], VALIDATION[1:])
    fc = raw_cutoff(val)
    settings = ismo.identification.IdentificationSettings()

    def scores(model: ismo.Robot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raw = validate(model, val, protocol="raw", cutoff=fc, filter_order=5)
        band = validate(model, val, settings=settings)
        return raw.rms, raw.relative_error, band.rms

    authors = authors_model(robot, p)
    a_raw, a_rel, a_band = scores(authors)
    ok = bool(np.all(np.abs(a_raw - np.array(AUTHORS_RMS)) <= 0.005 + 1e-9))
    row("UR10e: the authors' published model from UR10E_parameters.txt, their protocol, "
        "RMS per joint (mean) [N m]", _per(a_raw), "2.34 4.08 1.78 0.53 0.58 1.39 (to 0.01)",
        ok)  # fmt: skip
    row("same, relative error 100‖τm − τp‖/‖τm‖ per joint [%]", _per(a_rel, 1), "—", None)
    row("same, ismo's 5 Hz band (mean) [N m]", _per(a_band), "(1.49), issue", None)
    figures["authors"] = (a_raw, a_rel, a_band)
    cad_raw, _, cad_band = scores(robot)
    row("the URDF's CAD model, their protocol [N m]", _per(cad_raw), "9.57 (issue)", None)

    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = ismo.identify(robot, est, validation=None)
    elapsed = time.perf_counter() - t0
    i_raw, i_rel, i_band = scores(res.robot)
    authors_ok = bool(np.all(i_raw <= np.array(AUTHORS_RMS)))
    row("UR10e: `ismo identify` defaults (fit 635–3510 of the 30 s log), their protocol on "
        "ptp_10_points 700–4200 [N m]", _per(i_raw),
        "≤ the authors' on every joint, mean ≤ 1.6",
        authors_ok and bool(i_raw.mean() <= 1.6))  # fmt: skip
    worse = [f"joint {j + 1}: {i_raw[j]:.2f} > {AUTHORS_RMS[j]}" for j in range(6)
             if i_raw[j] > AUTHORS_RMS[j]]  # fmt: skip
    row("  joints above the authors'", ", ".join(worse) or "none", "none", not worse)
    row("same, relative error per joint [%]", _per(i_rel, 1), "—", None)
    row("same, ismo's 5 Hz band [N m]", _per(i_band), "mean ≤ 1.3", bool(i_band.mean() <= 1.3))
    sel = res.selection
    row("  what the data chose", sel.summary(robot.joint_names) if sel else "-", "—", None)
    row("  rotor inertia fitted [kg m²]", " ".join(f"{x:.3g}" for x in res.robot.armature),
        "authors: " + " ".join(f"{x:.3g}" for x in p["pi_drvs"]), None)  # fmt: skip
    row("  identify wall time on the 30 s log", f"{elapsed:.1f} s", "—", None)
    figures["identify"] = (i_raw, i_rel, i_band, res.prior_weight)

    # Drive gains from the unloaded / loaded runs.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        unl = _read(root, robot, UNLOADED[0], UNLOADED[1:], currents=True)
        lod = _read(root, robot, LOADED[0], LOADED[1:], currents=True)
        t0 = time.perf_counter()
        dg = estimate_drive_gains(robot, unl, lod, payload_mass=PAYLOAD_MASS,
                                  payload_frame="tool0")  # fmt: skip
    k_ref = p["drvGains"]
    rel = dg.gains / k_ref - 1.0
    row("UR10e drive gains from the unloaded and loaded 50 s runs [N m/A] (± std)",
        " ".join(f"{k:.3f}±{s:.2f}" for k, s in zip(dg.gains, dg.std, strict=True)),
        "within 10 % of " + " ".join(f"{k:g}" for k in k_ref),
        bool(np.all(np.abs(rel) <= 0.10)))  # fmt: skip
    row("  relative difference to drvGains per joint", " ".join(f"{x:+.1%}" for x in rel),
        "|·| ≤ 10 %", bool(np.all(np.abs(rel) <= 0.10)))  # fmt: skip
    figures["gains"] = (dg.gains, rel, time.perf_counter() - t0)

    # Payload mass on the loaded run (τ = K·i with the authors' K).
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        unl_k = _read(root, robot, UNLOADED[0], UNLOADED[1:])
        lod_k = _read(root, robot, LOADED[0], LOADED[1:])
        base = ismo.identify(robot, unl_k, validation=None)
        pl = ismo.identify(base.robot, lod_k, payload_frame="tool0", validation=None)
        pa = ismo.identify(authors, lod_k, payload_frame="tool0", validation=None)
    assert pl.payload is not None and pa.payload is not None
    m_ols = _ols_mass(authors, lod_k, "tool0")
    row("UR10e payload on the loaded run (tool0), model identified on the unloaded run [kg]",
        f"{pl.payload.mass:.3f} ± {pl.payload.std[0]:.3f}",
        "2.805; a gap > 5 % explained (docs/identify.md)",
        abs(pl.payload.mass / PAYLOAD_MASS - 1.0) <= 0.05)  # fmt: skip
    row("  same on the authors' model (consistent fit / ordinary least squares) [kg]",
        f"{pa.payload.mass:.3f} ± {pa.payload.std[0]:.3f} / {m_ols:.3f}", "—", None)  # fmt: skip
    figures["payload"] = (pl.payload.mass, pl.payload.std[0], pa.payload.mass, m_ols)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        long = _read(root, robot, LONG)
        t0 = time.perf_counter()
        ismo.identify(robot, long)
        t_long = time.perf_counter() - t0
    row(f"`identify` wall time on the 50 s UR10e log ({long.duration:.1f} s, "
        f"{len(long)} samples)", f"{t_long:.1f} s", "≤ 10 s", t_long <= 10.0)  # fmt: skip
    figures["time"] = t_long
    return figures


def _ols_mass(robot: ismo.Robot, log: Any, frame: str) -> float:
    """The payload mass of an ordinary least-squares fit of its 10 parameters [kg]."""
    data, _ = prepare_data(log)
    y = joint_torque_regressor(robot, data.q, data.velocity, data.acceleration)
    fr = robot.model.frames[robot.model.getFrameId(frame)]
    body = robot.model.joints[int(fr.parentJoint)].idx_v
    y_p = y[:, :, 10 * body : 10 * body + 10] @ _payload_map(fr.placement)
    rest = ismo.identification.model_torque(robot, data)
    a = y_p.reshape(-1, 10)
    b = (data.tau - rest).reshape(-1)
    return float(np.linalg.lstsq(a, b, rcond=None)[0][0])
