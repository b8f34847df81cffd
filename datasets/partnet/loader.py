"""The ``partnet`` loader: a PartNet-Mobility ``mobility.urdf`` → a monocular video of its joints opening.

The URDF is parsed and posed by ``yourdfpy`` (forward kinematics at each joint configuration); the
visual meshes (``textured_objs/*.obj``, or box / cylinder / sphere primitives) are read with trimesh.
World = the URDF's base frame: PartNet-Mobility's root fixed joint (``rpy="π/2 0 −π/2"`` from ``base``)
makes it z-up, and its units are taken as metres.

Parts: part 0 is the base (every link reached from the root through fixed joints); each revolute,
continuous or prismatic joint starts a part holding its child link and the links fixed to it. Every
such joint opens at once, from its lower limit (0 for a continuous joint) by ``opening_fraction`` of its
range (revolute ranges capped at ``max_revolute_deg``; continuous joints turn ``max_revolute_deg``),
with the eased profile of :class:`~arthoi_bench.datasets.artgs.video.VideoConfig`. The camera is chosen
among a ring of candidates around the object (24 views: 12 azimuths × 2 elevations) by
:func:`~arthoi_bench.datasets.artgs.video.choose_view`. Joint states are the URDF's joint values
(radians or metres from its zero); a joint nested under another moving part keeps its parent's motion
in its part transforms, while its axis and pivot describe the joint itself at frame 0.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from arthoi_bench.api import DatasetError, DatasetMissingError, Sample, UserError
from arthoi_bench.api.method import suggest
from arthoi_bench.datasets.artgs.video import (
    ArticulatedObject,
    VideoConfig,
    choose_view,
    opening_fraction,
    render_articulated_sample,
)

NAME = "partnet"
FORMAT_VERSION = 1
MOVABLE = ("revolute", "continuous", "prismatic")


@dataclass(frozen=True)
class PartNetConfig:
    """How PartNet-Mobility objects become videos."""

    video: VideoConfig = field(default_factory=VideoConfig)
    """Frames, fps, output size, profile."""
    opening_fraction: float = 0.8
    """Share of each joint's range it opens by (from its lower limit)."""
    max_revolute_deg: float = 90.0
    """Cap of a revolute opening, and the turn of a continuous joint, degrees."""
    fov_x_deg: float = 50.0
    """Horizontal field of view of the candidate cameras, degrees."""
    aspect: float = 0.75
    """Image height / width of the candidate cameras."""


def _require_yourdfpy() -> Any:
    try:
        import yourdfpy
    except ImportError:
        raise UserError(
            "the partnet loader needs yourdfpy: pip install 'arthoi-bench[data]' (or pip install yourdfpy)"
        ) from None
    return yourdfpy


def _mesh_path(urdf_path: Path, filename: str) -> Path:
    name = filename.split("://", 1)[1] if "://" in filename else filename
    return (urdf_path.parent / name).resolve()


def _visual_mesh(urdf_path: Path, link: str, visual: Any) -> Any:
    """One visual of a link as a trimesh in the link's frame (scale and origin applied)."""
    import trimesh

    geometry = visual.geometry
    where = f"{urdf_path}: link '{link}' visual '{visual.name or ''}'"
    if geometry is None:
        raise DatasetError(f"{where}: field 'geometry' is missing")
    if geometry.mesh is not None:
        path = _mesh_path(urdf_path, geometry.mesh.filename or "")
        if not path.is_file():
            raise DatasetError(f"{where}: field 'mesh.filename' names a missing file {path}")
        try:
            mesh = trimesh.load(path, process=False, force="mesh")
        except Exception as exc:  # trimesh raises many types on corrupt files
            raise DatasetError(f"{path}: unreadable mesh ({exc})") from None
        mesh = trimesh.Trimesh(np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces), process=False)
        if geometry.mesh.scale is not None:
            mesh.apply_scale(np.broadcast_to(np.asarray(geometry.mesh.scale, np.float64), 3))
    elif geometry.box is not None:
        mesh = trimesh.creation.box(extents=np.asarray(geometry.box.size, np.float64))
    elif geometry.cylinder is not None:
        mesh = trimesh.creation.cylinder(radius=geometry.cylinder.radius, height=geometry.cylinder.length)
    elif geometry.sphere is not None:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=geometry.sphere.radius)
    else:
        raise DatasetError(f"{where}: field 'geometry' holds no mesh, box, cylinder or sphere")
    if len(mesh.faces) == 0 or not np.isfinite(mesh.vertices).all():
        raise DatasetError(f"{where}: the mesh is empty or not finite")
    if visual.origin is not None:
        mesh.apply_transform(np.asarray(visual.origin, np.float64))
    return mesh


def _joint_span(joint: Any, config: PartNetConfig, urdf_path: Path) -> tuple[float, float]:
    """(start, end) joint values of a movable joint: radians or metres."""
    cap = math.radians(config.max_revolute_deg)
    if joint.type == "continuous":
        return 0.0, cap
    limit = joint.limit
    if limit is None or limit.lower is None or limit.upper is None:
        raise DatasetError(f"{urdf_path}: joint '{joint.name}' field 'limit' needs lower and upper")
    lower, upper = float(limit.lower), float(limit.upper)
    if not (math.isfinite(lower) and math.isfinite(upper)) or upper < lower:
        raise DatasetError(
            f"{urdf_path}: joint '{joint.name}' field 'limit' has lower {lower} > upper {upper}"
        )
    opening = config.opening_fraction * (upper - lower)
    if joint.type == "revolute":
        opening = min(opening, cap)
    return lower, lower + opening


def load_object(urdf_path: Path, config: PartNetConfig) -> tuple[ArticulatedObject, dict[str, Any]]:
    """Parse, pose and group a ``mobility.urdf`` into parts with their motion (T = ``config.video.n_frames``).

    Raises:
        DatasetError: a missing or malformed URDF or mesh, or an unsupported joint type, naming the file.
    """
    yourdfpy = _require_yourdfpy()
    if not urdf_path.is_file():
        raise DatasetError(f"{urdf_path}: missing")
    from lxml import etree  # a dependency of yourdfpy

    try:
        # yourdfpy recovers from malformed XML; a real dataset file that is not well formed is an error.
        etree.parse(str(urdf_path), etree.XMLParser(resolve_entities=False, no_network=True))
        urdf = yourdfpy.URDF.load(str(urdf_path), build_scene_graph=True, load_meshes=False)
    except Exception as exc:  # lxml and yourdfpy raise many types on malformed files
        raise DatasetError(f"{urdf_path}: not a readable URDF ({exc})") from None
    joints = list(urdf.robot.joints)
    bad = [f"{j.name} ({j.type})" for j in joints if j.type not in (*MOVABLE, "fixed")]
    if bad:
        raise DatasetError(f"{urdf_path}: unsupported joint types {bad}; partnet reads fixed and {MOVABLE}")
    parent_joint = {j.child: j for j in joints}
    movable = [j for j in joints if j.type in MOVABLE]
    part_of_joint = {j.name: k for k, j in enumerate(movable, start=1)}

    def part_of(link: str) -> int:
        while link in parent_joint:
            joint = parent_joint[link]
            if joint.type in MOVABLE:
                return part_of_joint[joint.name]
            link = joint.parent
        return 0

    spans = [_joint_span(j, config, urdf_path) for j in movable]
    actuated = list(urdf.actuated_joint_names)
    if sorted(actuated) != sorted(j.name for j in movable):
        raise DatasetError(f"{urdf_path}: mimic joints are not supported (actuated: {actuated})")

    def link_poses(fraction: float) -> dict[str, np.ndarray]:
        values = {j.name: s + fraction * (e - s) for j, (s, e) in zip(movable, spans, strict=True)}
        urdf.update_cfg(np.array([values[name] for name in actuated], np.float64))
        return {
            link: np.asarray(urdf.get_transform(link, urdf.base_link), np.float64) for link in urdf.link_map
        }

    poses0 = link_poses(0.0)
    n_parts = len(movable) + 1
    pieces: list[list[Any]] = [[] for _ in range(n_parts)]
    for link_name, link in urdf.link_map.items():
        for visual in link.visuals:
            mesh = _visual_mesh(urdf_path, link_name, visual)
            mesh.apply_transform(poses0[link_name])
            pieces[part_of(link_name)].append(mesh)
    empty = [k for k in range(n_parts) if not pieces[k]]
    if empty:
        names = ["base" if k == 0 else movable[k - 1].child for k in empty]
        raise DatasetError(f"{urdf_path}: parts without visual geometry: links {names}")
    import trimesh

    meshes = [trimesh.util.concatenate(p) if len(p) > 1 else p[0] for p in pieces]
    fraction = opening_fraction(config.video.n_frames, config.video.profile)
    transforms = np.broadcast_to(np.eye(4), (n_parts, len(fraction), 4, 4)).copy()
    for t, s in enumerate(fraction):
        poses = link_poses(float(s))
        for k, joint in enumerate(movable, start=1):
            transforms[k, t] = poses[joint.child] @ np.linalg.inv(poses0[joint.child])
    axes, pivots = np.zeros((n_parts, 3)), np.zeros((n_parts, 3))
    states = np.zeros((n_parts, len(fraction)))
    for k, (joint, (start, end)) in enumerate(zip(movable, spans, strict=True), start=1):
        child2world = poses0[joint.child]
        axis = np.asarray(joint.axis if joint.axis is not None else (1.0, 0.0, 0.0), np.float64)
        if not np.isfinite(axis).all() or np.linalg.norm(axis) < 1e-9:
            raise DatasetError(f"{urdf_path}: joint '{joint.name}' field 'axis' is zero or not finite")
        world_axis = child2world[:3, :3] @ axis
        axes[k] = world_axis / np.linalg.norm(world_axis)
        pivots[k] = child2world[:3, 3]
        states[k] = start + fraction * (end - start)
    obj = ArticulatedObject(
        meshes=meshes,
        names=("base",) + tuple(j.child for j in movable),
        joint_types=("fixed",) + tuple("prismatic" if j.type == "prismatic" else "revolute" for j in movable),
        axes=axes,
        pivots=pivots,
        transforms=transforms,
        states=states,
    )
    provenance = {
        "joints": [
            {"name": j.name, "type": j.type, "start": s, "end": e}
            for j, (s, e) in zip(movable, spans, strict=True)
        ]
    }
    return obj, provenance


def ring_cameras(obj: ArticulatedObject, config: PartNetConfig) -> list[Any]:
    """24 candidate cameras (12 azimuths × elevations 20° and 40°) that frame the whole motion.

    Each looks at the centre of the bounding box of every part at the first, middle and last frame, from
    ``radius / sin(fov / 2) · 1.1`` away (``radius`` = half the box's diagonal), z up.
    """
    from arthoi_bench.render.raycast import PinholeCamera, intrinsics_from_fov, look_at

    n_frames = obj.transforms.shape[1]
    corners = []
    for t in sorted({0, (n_frames - 1) // 2, n_frames - 1}):
        for mesh, transform in zip(obj.meshes, obj.transforms[:, t], strict=True):
            corners.append(np.asarray(mesh.vertices) @ transform[:3, :3].T + transform[:3, 3])
    points = np.concatenate(corners)
    low, high = points.min(axis=0), points.max(axis=0)
    centre, radius = 0.5 * (low + high), 0.5 * float(np.linalg.norm(high - low))
    width = config.video.max_size
    height = max(1, round(width * config.aspect))
    fov_x = math.radians(config.fov_x_deg)
    fov_y = 2 * math.atan(math.tan(fov_x / 2) * height / width)
    distance = radius / math.sin(min(fov_x, fov_y) / 2) * 1.1
    K = intrinsics_from_fov(width, height, fov_x)
    cameras = []
    for elevation in (math.radians(20.0), math.radians(40.0)):
        for azimuth in np.radians(np.arange(0.0, 360.0, 30.0)):
            direction = np.array(
                [
                    math.cos(azimuth) * math.cos(elevation),
                    math.sin(azimuth) * math.cos(elevation),
                    math.sin(elevation),
                ]
            )
            cameras.append(PinholeCamera(K, look_at(centre + distance * direction, centre), width, height))
    return cameras


def load_urdf_sample(urdf_path: Path, sample_id: str, config: PartNetConfig = PartNetConfig()) -> Sample:
    """Load one ``mobility.urdf`` as a rendered monocular sample (inputs and ground truth)."""
    obj, provenance = load_object(urdf_path, config)
    cameras = ring_cameras(obj, config)
    index = choose_view(obj, cameras)
    provenance = {
        "dataset": NAME,
        "format_version": FORMAT_VERSION,
        "urdf": str(urdf_path),
        "camera_candidate": index,
        "config": asdict(config),
        **provenance,
    }
    return render_articulated_sample(
        sample_id, obj, cameras[index], config.video, str(urdf_path), provenance=provenance
    )


class PartNetDataset:
    """PartNet-Mobility objects under ``<root>/partnet/<id>/mobility.urdf``; sample id = the folder name."""

    def __init__(self, root: Path, config: PartNetConfig = PartNetConfig()) -> None:
        self.name = NAME
        self.root = Path(root) / NAME
        self.config = config
        if not self.root.is_dir():
            raise DatasetMissingError(
                f"no PartNet-Mobility data at {self.root}: put object folders there (<id>/mobility.urdf with "
                f"its textured_objs/) and point --data-root / ARTHOI_DATA at {Path(root)}"
            )
        self.urdfs = {p.parent.name: p for p in sorted(self.root.glob("*/mobility.urdf"))}
        if not self.urdfs:
            raise DatasetError(f"{self.root}: no <id>/mobility.urdf (docs/datasets.md, partnet)")

    def ids(self) -> list[str]:
        """Object folder names, sorted."""
        return sorted(self.urdfs)

    def get(self, sample_id: str) -> Sample:
        """Render one object's sample; errors name the file and field."""
        if sample_id not in self.urdfs:
            raise DatasetError(f"{NAME}: unknown sample '{sample_id}'{suggest(sample_id, self.ids())}")
        return load_urdf_sample(self.urdfs[sample_id], sample_id, self.config)

    def fingerprint(self) -> dict[str, Any]:
        """Name, version, rendering config and a digest of every ``mobility.urdf``."""
        digest = hashlib.sha256()
        for sample_id in self.ids():
            digest.update(sample_id.encode() + self.urdfs[sample_id].read_bytes())
        return {"name": NAME, "version": str(FORMAT_VERSION), "config": asdict(self.config),
                "digest": digest.hexdigest()[:16]}  # fmt: skip
