"""``ismo localize``: which link was touched, where and how hard, from a recorded log.

The parser and the command live here, next to the localizer; ``ismo.cli`` registers them
with :func:`add_parser`, passing itself as ``shared`` (its robot and log options and
readers), so this module never imports the command line module (no import cycle).
"""

from __future__ import annotations

import argparse
import csv
import logging
from pathlib import Path
from typing import Any

import numpy as np

from ismo.errors import InvalidParameterError

__all__ = ["COLUMNS", "add_parser", "run", "write_contacts"]

#: Columns of the contacts CSV, in order.
COLUMNS = (
    "t",
    "contact",
    "link",
    "point_x",
    "point_y",
    "point_z",
    "point_link_x",
    "point_link_y",
    "point_link_z",
    "force_x",
    "force_y",
    "force_z",
    "residual",
    "ambiguity",
    "ambiguous",
    "valid",
)


def add_parser(subparsers: Any, shared: Any) -> argparse.ArgumentParser:
    """Add ``localize`` to the ``ismo`` command's subparsers.

    Args:
        subparsers: the ``add_subparsers()`` object of the ``ismo`` parser.
        shared: the command line module (``add_robot_options``, ``add_log_options``,
            ``check_robot_args``, ``robot_from_args``, ``log_format_from_args``,
            ``read_log_from_args``, ``run_observer``).

    Returns:
        The new subparser.
    """
    p = subparsers.add_parser(
        "localize",
        help="locate contacts (link, point, force) on the robot's collision geometry",
        description=(
            "Run the ISMO (default gains) on a log of q [rad] and tau [N m], then locate "
            "each contact on the URDF's collision geometry: the touched link, the point "
            "(world and link frame [m]), the force on the robot (world frame [N], pushing "
            "into the surface within a friction cone), the residual ||tau_ext - J_p^T f|| "
            "[N m] and an ambiguity [m] (how far away a point still explains the torque "
            "as well; inf where another link does) with its flag. The noise of the "
            "estimate is measured on a contact-free part of the log (--calibration). See "
            "docs/localization.md.\n\n"
            "Output CSV, one row per sample and contact (contact 0, and 1 for a second "
            "simultaneous one; link empty where there is none): " + ", ".join(COLUMNS) + "."
        ),
        formatter_class=getattr(shared, "_Formatter", argparse.HelpFormatter),
    )
    shared.add_robot_options(p)
    shared.add_log_options(p)
    p.add_argument("--out", type=Path, required=True, metavar="FILE.csv",
                   help="the contacts (CSV)")  # fmt: skip
    p.add_argument("--plot", type=Path, default=None, metavar="FIGURE",
                   help="figure: the collision geometry at the contact instant with the point "
                   "and force, and the touched link over time (needs ismo[plot])")  # fmt: skip
    p.add_argument("--calibration", default="0,1", metavar="T0,T1",
                   help="contact-free window of the log [s] whose estimate gives the noise "
                   "(default 0,1: the first second)")  # fmt: skip
    p.add_argument(
        "--noise",
        type=float,
        nargs="+",
        default=None,
        metavar="NM",
        help="noise of the estimate per joint [N m] instead of --calibration",
    )
    p.add_argument("--urdf-collision", type=Path, default=None, metavar="FILE.urdf",
                   help="URDF whose collision geometry is used (default: the robot's)")  # fmt: skip
    p.set_defaults(func=lambda args: run(args, shared))
    return p


def _window(text: str, t: Any) -> Any:
    try:
        t0, t1 = (float(x) for x in text.split(","))
    except ValueError as exc:
        raise InvalidParameterError(
            f"--calibration must be T0,T1 in seconds (e.g. 0,1), but got {text!r}.",
            name="--calibration",
            value=text,
        ) from exc
    t_rel = np.asarray(t) - float(t[0])
    mask = (t_rel >= t0) & (t_rel < t1)
    if np.count_nonzero(mask) < 10:
        raise InvalidParameterError(
            f"--calibration {text!r} holds {int(np.count_nonzero(mask))} samples of the log "
            f"(0 to {t_rel[-1]:.3f} s); choose a contact-free window of at least 10 samples.",
            name="--calibration",
            value=text,
        )
    return mask


def run(args: argparse.Namespace, shared: Any) -> int:
    """Run ``ismo localize``; returns the exit code."""
    from ismo.io.gain_cache import default_gains
    from ismo.localization.geometry import ContactSurface
    from ismo.localization.localizer import ContactLocalizer
    from ismo.observers.registry import make_observer

    if args.out.suffix.lower() != ".csv":
        raise InvalidParameterError(
            f"--out {str(args.out)!r} must be a .csv file.", name="--out", value=args.out
        )
    shared.check_robot_args(args)
    if not args.log.exists():
        raise InvalidParameterError(
            f"--log {str(args.log)!r} does not exist; check the path.", name="--log", value=args.log
        )
    robot = shared.robot_from_args(args)
    fmt = shared.log_format_from_args(args)
    log = shared.read_log_from_args(args, robot, fmt)
    print(f"log: {log.source}: {len(log)} samples, dt = {log.dt:.6g} s, {log.duration:.3f} s")
    logging.getLogger("trimesh").setLevel(logging.ERROR)
    surface = ContactSurface.from_robot(robot, urdf=args.urdf_collision)
    print(
        f"surface: {len(surface)} points on {', '.join(surface.links)}"
        + (f"; no collision geometry: {', '.join(surface.missing)}" if surface.missing else "")
    )
    gains = default_gains(robot, log.dt).gains
    observer = make_observer("ismo", robot, dt=log.dt, gains=gains)
    est = shared.run_observer(observer, log)
    if args.noise is not None:
        noise = np.asarray(args.noise, dtype=float)
        if noise.size not in (1, robot.nv):
            raise InvalidParameterError(
                f"--noise takes one value or {robot.nv} (one per joint), got {noise.size}.",
                name="--noise",
                value=args.noise,
            )
        loc = ContactLocalizer(robot, noise, log.dt, surface=surface)
    else:
        mask = _window(args.calibration, log.t) & np.asarray(est.valid)
        loc = ContactLocalizer.from_contact_free_run(
            robot, est.tau_ext[mask], log.dt, surface=surface
        )
    print("noise [N m]: " + ", ".join(f"{x:.3g}" for x in loc.noise))
    result = loc.localize(log.q, est.tau_ext, t=log.t, valid=est.valid)
    write_contacts(args.out, result)
    n = int(np.count_nonzero(result.in_contact))
    names = sorted({x for x in result.link_names(0) if x})
    print(f"contacts: {n} of {len(result)} samples" + (f" on {', '.join(names)}" if names else ""))
    print(f"wrote {args.out}")
    if args.plot is not None:
        from ismo.localization.plotting import plot_contacts

        path = plot_contacts(robot, surface, log.q, result, args.plot,
                             title=f"contacts located in {Path(args.log).name}")  # fmt: skip
        print(f"figure: {path}")
    return 0


def write_contacts(path: str | Path, result: Any) -> Path:
    """Write a :class:`~ismo.localization.LocalizationResult` as the contacts CSV.

    One row per sample for contact 0 (empty link and NaN where there is none) and one
    more row for each sample with a second contact; columns :data:`COLUMNS`.
    """
    out = Path(path)
    with out.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(COLUMNS)
        for k in range(len(result)):
            for slot in range(result.link_index.shape[1]):
                li = int(result.link_index[k, slot])
                if slot > 0 and li < 0:
                    continue
                w.writerow(
                    [
                        f"{result.t[k]:.6f}",
                        slot,
                        result.links[li] if li >= 0 else "",
                        *(f"{x:.6g}" for x in result.point[k, slot]),
                        *(f"{x:.6g}" for x in result.point_link[k, slot]),
                        *(f"{x:.6g}" for x in result.force[k, slot]),
                        f"{result.residual[k]:.6g}",
                        f"{result.ambiguity[k, slot]:.6g}",
                        int(result.ambiguous[k, slot]),
                        int(result.valid[k]),
                    ]
                )
    return out
