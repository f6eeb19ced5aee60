"""The robot's touchable surface: points sampled on the URDF's collision geometry.

:class:`ContactSurface` reads every ``<collision>`` element of the links that move (meshes
through trimesh, boxes, cylinders and spheres as trimesh primitives), places it in its
link's frame with the element's ``<origin>``, and samples the surface of each link evenly
(about one point per ``spacing²`` of area) with the outward face normal of each point.
Every point is then stored in the frame of the Pinocchio joint that moves the link
(links merged by fixed or locked joints share their parent's joint), which is what the
localizer's per-joint Jacobians need.

A link without collision geometry cannot be localized on: it is listed in
:attr:`ContactSurface.missing` and its contacts are explained, if at all, by the geometry
of other links. A URDF without any collision geometry on a moving link is refused with
:class:`~ismo.errors.URDFError` (the message says how to add it). Links fixed to the world
(the base) are skipped: a force there produces no joint torque.

trimesh and yourdfpy are imported when a surface is built, not by ``import ismo``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ismo._types import FloatArray
from ismo._validation import positive_scalar
from ismo.errors import InvalidParameterError, URDFError, URDFNotFoundError

if TYPE_CHECKING:
    from ismo.model.robot import Robot

__all__ = ["ContactSurface", "LinkMesh", "urdf_path"]

#: Default spacing of the surface points [m].
DEFAULT_SPACING = 0.008
#: Neighbours of each point kept for the local search [-].
NEIGHBOURS = 8


@dataclass(frozen=True)
class LinkMesh:
    """One link's collision geometry as a triangle mesh in the link frame.

    Attributes:
        link: URDF link name.
        vertices: shape (V, 3) [m], in the link frame.
        faces: shape (F, 3), vertex indices.
    """

    link: str
    vertices: FloatArray
    faces: NDArray[np.int_]


@dataclass(frozen=True)
class ContactSurface:
    """Points on the collision geometry of a robot's moving links.

    Attributes:
        links: URDF names of the links with geometry, shape (L,).
        link_joint: Pinocchio joint index moving each link, shape (L,).
        link_placement: pose of each link frame in its joint's frame, shape (L, 4, 4)
            (rotation [1], translation [m]).
        link_of: link index (into ``links``) of every point, shape (K,).
        points_link: points in their link frame, shape (K, 3) [m].
        normals_link: outward unit normals in the link frame, shape (K, 3) [1].
        points_joint: the points in their joint's frame, shape (K, 3) [m].
        normals_joint: the normals in their joint's frame, shape (K, 3) [1].
        neighbours: for each point, the indices of its nearest points on the same link,
            shape (K, NEIGHBOURS) (itself excluded; repeated where a link has few points).
        spacing: the sampling's nominal spacing [m].
        meshes: the links' merged collision meshes (for figures), one per link.
        missing: moving links that have no collision geometry (not localizable).
    """

    links: tuple[str, ...]
    link_joint: NDArray[np.intp]
    link_placement: FloatArray
    link_of: NDArray[np.intp]
    points_link: FloatArray
    normals_link: FloatArray
    points_joint: FloatArray
    normals_joint: FloatArray
    neighbours: NDArray[np.intp]
    spacing: float
    meshes: tuple[LinkMesh, ...] = field(repr=False)
    missing: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        """Check that the per-point arrays agree."""
        k = self.points_link.shape[0]
        for name in ("normals_link", "points_joint", "normals_joint"):
            if getattr(self, name).shape != (k, 3):
                raise InvalidParameterError(
                    f"ContactSurface.{name} must have shape ({k}, 3).", name=name, value=None
                )
        if self.link_of.shape != (k,) or k == 0:
            raise InvalidParameterError(
                "ContactSurface needs at least one point and one link index per point.",
                name="link_of",
                value=None,
            )
        if len(self.links) != len(self.link_joint) or len(self.meshes) != len(self.links):
            raise InvalidParameterError(
                "ContactSurface.links, link_joint and meshes must have one entry per link.",
                name="links",
                value=self.links,
            )

    def __len__(self) -> int:
        """Number of surface points K."""
        return int(self.points_link.shape[0])

    @classmethod
    def from_robot(
        cls,
        robot: Robot,
        *,
        urdf: str | Path | None = None,
        spacing: float = DEFAULT_SPACING,
        seed: int = 0,
    ) -> ContactSurface:
        """Sample the collision geometry of ``robot``'s URDF.

        Args:
            robot: the robot (its Pinocchio frames give each link's joint and placement).
            urdf: the URDF file (default: the one ``robot`` was loaded from); its
                ``package://`` and relative mesh paths are resolved from its folder.
            spacing: mean distance between neighbouring points [m].
            seed: seed of the sampling.

        Raises:
            URDFNotFoundError: no URDF file is known or it does not exist.
            URDFError: no moving link has collision geometry, or a mesh cannot be read.
        """
        import trimesh
        import yourdfpy
        from scipy.spatial import cKDTree

        h = positive_scalar("spacing", spacing)
        path = Path(urdf) if urdf is not None else urdf_path(robot)
        if not path.is_file():
            raise URDFNotFoundError(
                f"URDF {str(path)!r} for the contact surface does not exist; pass urdf=."
            )
        try:
            model_urdf = yourdfpy.URDF.load(
                str(path),
                build_scene_graph=False,
                load_meshes=False,
                load_collision_meshes=False,
                filename_handler=lambda name: _resolve(name, path),
            )
        except Exception as exc:  # yourdfpy raises many kinds
            raise URDFError(f"Cannot read URDF {str(path)!r}: {exc}") from exc
        model = robot.model
        rng = np.random.default_rng(seed)
        links: list[str] = []
        joints: list[int] = []
        placements: list[FloatArray] = []
        meshes: list[LinkMesh] = []
        missing: list[str] = []
        pts: list[FloatArray] = []
        nrm: list[FloatArray] = []
        owner: list[NDArray[np.intp]] = []
        for link in model_urdf.robot.links:
            if not model.existFrame(link.name):
                continue  # removed with a subtree
            frame = model.frames[model.getFrameId(link.name)]
            jid = int(frame.parentJoint)
            if jid == 0:
                continue  # fixed to the world: no joint torque
            parts = [_element_mesh(c, path, trimesh) for c in link.collisions]
            parts = [p for p in parts if p is not None and len(p.faces)]
            if not parts:
                missing.append(link.name)
                continue
            mesh: Any = trimesh.util.concatenate(parts) if len(parts) > 1 else parts[0]
            count = max(8, int(round(2.0 * float(mesh.area) / (h * h))))
            # Poisson-disk sampling: rejects candidates closer than 0.8 h (so fewer than
            # ``count`` points come back, about one per h² of area).
            with _quiet(trimesh):
                p, faces = trimesh.sample.sample_surface_even(mesh, count, radius=0.8 * h, seed=rng)
            if len(p) < 4:
                p, faces = trimesh.sample.sample_surface(mesh, count, seed=rng)
            idx = len(links)
            links.append(link.name)
            joints.append(jid)
            placements.append(np.asarray(frame.placement.homogeneous, dtype=np.float64))
            meshes.append(
                LinkMesh(link.name, np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces))
            )
            pts.append(np.asarray(p, dtype=np.float64))
            nrm.append(np.asarray(mesh.face_normals[faces], dtype=np.float64))
            owner.append(np.full(len(p), idx, dtype=np.intp))
        if not links:
            raise URDFError(
                f"{str(path)!r} has no <collision> geometry on any moving link, so contacts "
                "cannot be placed on the robot's surface. Add <collision> elements (meshes, "
                "boxes, cylinders or spheres) to the links, or use ismo.contact_wrench at a "
                "named frame instead."
            )
        points = np.concatenate(pts)
        normals = np.concatenate(nrm)
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        link_of = np.concatenate(owner)
        place = np.stack(placements)
        rot, trans = place[link_of, :3, :3], place[link_of, :3, 3]
        neighbours = np.empty((len(points), NEIGHBOURS), dtype=np.intp)
        for idx in range(len(links)):
            members = np.flatnonzero(link_of == idx)
            k = min(NEIGHBOURS + 1, len(members))
            _, nn = cKDTree(points[members]).query(points[members], k=k)
            nn = np.asarray(nn).reshape(len(members), k)[:, 1:] if k > 1 else nn
            nn = np.resize(nn, (len(members), NEIGHBOURS)) if nn.size else members[:, None]
            neighbours[members] = members[np.asarray(nn, dtype=np.intp)]
        return cls(
            links=tuple(links),
            link_joint=np.asarray(joints, dtype=np.intp),
            link_placement=place,
            link_of=link_of,
            points_link=points,
            normals_link=normals,
            points_joint=np.einsum("kij,kj->ki", rot, points) + trans,
            normals_joint=np.einsum("kij,kj->ki", rot, normals),
            neighbours=neighbours,
            spacing=h,
            meshes=tuple(meshes),
            missing=tuple(missing),
        )

    def link_index(self, name: str) -> int:
        """Index of link ``name`` in :attr:`links`.

        Raises:
            InvalidParameterError: the link has no geometry here (lists the valid ones).
        """
        if name not in self.links:
            raise InvalidParameterError(
                f"Link {name!r} has no contact surface; links with collision geometry: "
                f"{', '.join(self.links)}.",
                name="link",
                value=name,
            )
        return self.links.index(name)


class _quiet:
    """Silence trimesh's logger (its "only got N/M samples" is expected here)."""

    def __init__(self, trimesh: Any) -> None:
        import logging

        self._log = logging.getLogger("trimesh")
        self._level = self._log.level

    def __enter__(self) -> None:
        import logging

        self._log.setLevel(logging.ERROR)

    def __exit__(self, *exc: object) -> None:
        self._log.setLevel(self._level)


def urdf_path(robot: Robot) -> Path:
    """The URDF file ``robot`` was loaded from (example-robot-data names included).

    Raises:
        URDFNotFoundError: the robot was not loaded from a file ismo can find.
    """
    source = robot.source
    if source.startswith("example-robot-data:"):
        import example_robot_data

        return Path(example_robot_data.load(source.split(":", 1)[1]).urdf)
    path = Path(source)
    if not path.is_file():
        raise URDFNotFoundError(
            f"The robot's source {source!r} is not a URDF file; pass urdf= with the file it "
            "was loaded from (its collision geometry gives the contact surface)."
        )
    return path


def _resolve(name: str, urdf: Path) -> str:
    """A mesh path of the URDF: package:// URIs by searching the URDF's parent folders."""
    if name.startswith("file://"):
        return name[len("file://") :]
    if name.startswith("package://"):
        package, _, rest = name[len("package://") :].partition("/")
        for parent in urdf.resolve().parents:
            if parent.name == package and (parent / rest).exists():
                return str(parent / rest)
            if (parent / package / rest).exists():
                return str(parent / package / rest)
        for parent in urdf.resolve().parents:  # a package folder named otherwise
            if (parent / rest).exists():
                return str(parent / rest)
        return name
    p = Path(name)
    return str(p if p.is_absolute() else urdf.parent / p)


def _element_mesh(collision: Any, urdf: Path, trimesh: Any) -> Any:
    """A collision element as a trimesh in its link frame, or None."""
    geom = collision.geometry
    origin = np.eye(4) if collision.origin is None else np.asarray(collision.origin, float)
    if geom.box is not None:
        mesh = trimesh.creation.box(extents=np.asarray(geom.box.size, float))
    elif geom.cylinder is not None:
        mesh = trimesh.creation.cylinder(
            radius=float(geom.cylinder.radius), height=float(geom.cylinder.length), sections=32
        )
    elif geom.sphere is not None:
        mesh = trimesh.creation.icosphere(subdivisions=3, radius=float(geom.sphere.radius))
    elif geom.mesh is not None:
        file = _resolve(geom.mesh.filename, urdf)
        try:
            mesh = trimesh.load(file, force="mesh")
        except Exception as exc:
            raise URDFError(
                f"Cannot read collision mesh {geom.mesh.filename!r} of {str(urdf)!r} "
                f"(looked for {file!r}): {exc}"
            ) from exc
        if geom.mesh.scale is not None:
            scale = np.broadcast_to(np.asarray(geom.mesh.scale, float), (3,))
            mesh.apply_scale(scale)
    else:
        return None
    mesh.apply_transform(origin)
    return mesh
