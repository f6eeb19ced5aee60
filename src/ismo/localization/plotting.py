"""Figure of located contacts: the robot's collision geometry with the contact, and a timeline.

matplotlib is imported when a figure is drawn (extra ``ismo[plot]``).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ismo.errors import MissingDependencyError

if TYPE_CHECKING:
    from ismo.localization.geometry import ContactSurface
    from ismo.localization.localizer import LocalizationResult
    from ismo.model.robot import Robot

__all__ = ["plot_contacts"]


def plot_contacts(
    robot: Robot,
    surface: ContactSurface,
    q: Any,
    result: LocalizationResult,
    path: str | Path,
    *,
    sample: int | None = None,
    title: str | None = None,
) -> Path:
    """Draw the robot at a contact instant with the point and force, and the link timeline.

    Left: every link's collision mesh at ``q[sample]`` (world frame [m]), the located
    points and force arrows (length 1 cm per N; red, ambiguous ones orange). Right, top:
    which link was touched over t [s] (one row per link, slot 0 filled, slot 1 hollow);
    bottom: ‖f̂‖ [N] per contact.

    Args:
        robot: the robot.
        surface: the localizer's surface (its meshes are drawn).
        q: joint positions of the run, shape (N, nv) [rad].
        result: the localizer's output on the run.
        path: output file; the format follows the suffix.
        sample: the instant drawn (default: the sample of largest located force).
        title: the figure's title.

    Returns:
        The path written.
    """
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # type: ignore[import-untyped]
    except ImportError as exc:  # pragma: no cover - the plot extra is missing
        raise MissingDependencyError(
            "The figure needs matplotlib; pip install 'ismo[plot]'."
        ) from exc
    import pinocchio as pin

    qs = np.asarray(q, dtype=np.float64)
    mag = np.linalg.norm(np.nan_to_num(result.force), axis=2)  # (N, 2)
    if sample is None:
        sample = int(np.argmax(mag.max(axis=1))) if np.any(mag > 0) else 0
    fig = plt.figure(figsize=(13, 6.5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, robot.to_pinocchio(qs[sample]))
    touched = {int(i) for i in result.link_index[sample] if i >= 0}
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for li, mesh in enumerate(surface.meshes):
        m = data.oMf[model.getFrameId(mesh.link)]
        v = mesh.vertices @ np.asarray(m.rotation).T + np.asarray(m.translation)
        lo, hi = np.minimum(lo, v.min(axis=0)), np.maximum(hi, v.max(axis=0))
        faces = v[mesh.faces[:: max(1, len(mesh.faces) // 600)]]
        color = (0.55, 0.75, 1.0, 0.35) if li in touched else (0.7, 0.7, 0.7, 0.18)
        ax.add_collection3d(Poly3DCollection(faces, facecolor=color, edgecolor="none"))
    for slot in range(result.link_index.shape[1]):
        if result.link_index[sample, slot] < 0:
            continue
        p, f = result.point[sample, slot], result.force[sample, slot]
        col = "orange" if result.ambiguous[sample, slot] else "red"
        ax.scatter(*p, color=col, s=40, depthshade=False)
        tail = p - 0.01 * f  # the arrow ends at the point: the force pushes into the surface
        ax.quiver(*tail, *(0.01 * f), color=col, linewidth=2, arrow_length_ratio=0.2)
        name = result.links[int(result.link_index[sample, slot])]
        ax.text(*tail, f"{name}\n{np.linalg.norm(f):.1f} N", color=col, fontsize=8)
    centre, span = (lo + hi) / 2, float(np.max(hi - lo)) / 2
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre, strict=True):
        setter(c - span, c + span)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(f"collision geometry at t = {result.t[sample]:.3f} s")
    t = result.t
    ax1 = fig.add_subplot(2, 2, 2)
    for slot, marker in ((0, "o"), (1, "s")):
        idx = result.link_index[:, slot]
        on = idx >= 0
        ax1.scatter(t[on], idx[on], s=6, marker=marker,
                    facecolors="C0" if slot == 0 else "none", edgecolors="C0",
                    label=f"contact {slot + 1}")  # fmt: skip
    amb = result.ambiguous[:, 0] & (result.link_index[:, 0] >= 0)
    ax1.scatter(t[amb], result.link_index[amb, 0], s=6, color="orange", label="ambiguous")
    ax1.set_yticks(range(len(result.links)))
    ax1.set_yticklabels(result.links, fontsize=7)
    ax1.set_xlim(t[0], t[-1])
    ax1.set_title("touched link")
    ax1.legend(fontsize=7, loc="upper right")
    ax2 = fig.add_subplot(2, 2, 4, sharex=ax1)
    for slot in range(result.link_index.shape[1]):
        ax2.plot(t, np.where(result.link_index[:, slot] >= 0, mag[:, slot], np.nan),
                 label=f"contact {slot + 1}")  # fmt: skip
    ax2.axvline(t[sample], color="k", lw=0.5)
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel("‖f̂‖ [N]")
    ax2.legend(fontsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
