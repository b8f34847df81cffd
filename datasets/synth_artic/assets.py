"""Articulated object assets for synth-artic: data model, MuJoCo loaders and the asset registry.

An :class:`ArticulatedAsset` is a static base (part 0) plus moving parts, each a triangle mesh in
world coordinates (metres, right-handed, z-up, floor at z = 0; docs/conventions.md) with the object
in its **closed** state, and one joint per moving part (revolute about ``(pivot, axis)`` or prismatic
along ``axis``). Every asset is returned in a normalised pose: standing on the floor (min z = 0),
its horizontal bounding-box centre at x = y = 0 and turned about z so that ``front`` = (0, -1, 0),
i.e. a camera on the -y side sees the parts open towards it.

Real assets come from Meta-World (MIT) and the Gymnasium-Robotics Franka kitchen (Apache-2.0) as
MJCF + STL, compiled by MuJoCo; those packages are only used as asset folders (they are located with
``importlib.util.find_spec`` and never imported). Procedural assets live in
:mod:`arthoi_bench.datasets.synth_artic.procedural`.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import importlib.util
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal, get_args

import numpy as np
import trimesh

from arthoi_bench.api.errors import DatasetError

if TYPE_CHECKING:  # mujoco is imported lazily: procedural assets do not need it
    import mujoco

__all__ = [
    "INSTALL_HINT",
    "MAX_EDGE_M",
    "MUJOCO_ASSET_NAMES",
    "PROCEDURAL_KINDS",
    "ArticulatedAsset",
    "AssetPackageMissingError",
    "AssetPart",
    "Category",
    "JointType",
    "ProceduralKind",
    "base_overlap_fraction",
    "grid_box",
    "list_assets",
    "load_asset",
    "load_mujoco_asset",
    "make_procedural_asset",
    "place_asset",
    "subdivide_mesh",
]

JointType = Literal["fixed", "revolute", "prismatic"]
Category = Literal[
    "door", "drawer", "laptop", "microwave", "fridge", "cabinet", "two_door_cabinet", "slide_cabinet"
]
ProceduralKind = Literal["cabinet", "fridge", "drawer", "microwave", "laptop", "two_door_cabinet"]

PROCEDURAL_KINDS: tuple[str, ...] = get_args(ProceduralKind)
MUJOCO_ASSET_NAMES: tuple[str, ...] = (
    "metaworld-door",
    "metaworld-drawer",
    "metaworld-laptop",
    "kitchen-microwave",
    "kitchen-hingecabinet",
    "kitchen-slidecabinet",
)
INSTALL_HINT = "pip install metaworld==3.1.1 gymnasium-robotics==1.4.2"

# Renderers colour vertices, so long triangle edges would blur a procedural texture: every mesh is
# split until no edge is longer than this (metres).
MAX_EDGE_M = 0.05
_UNIT_TOL = 1e-6


class AssetPackageMissingError(DatasetError, FileNotFoundError):
    """The package that ships an asset's files (metaworld, gymnasium_robotics) is not installed."""


@dataclass(frozen=True, eq=False)
class AssetPart:
    """One rigid part of an articulated asset.

    Attributes:
        name: Part name (the MJCF body name, or e.g. ``"door"`` for procedural parts).
        mesh: Triangle mesh in world coordinates (metres, z-up) with the object CLOSED. Per-face
            colours (``mesh.visual.face_colors``) are set where the source has them. Treat as
            read-only (assets are cached); :meth:`ArticulatedAsset.posed_mesh` returns copies.
        joint_type: ``"fixed"`` for the static base (part 0), else ``"revolute"`` or ``"prismatic"``.
        axis: (3,) unit joint axis in world coordinates, zeros for a fixed part. Its sign makes a
            positive opening the physically valid one: right-hand rotation about ``axis``
            (revolute) or translation along ``axis`` (prismatic).
        pivot: (3,) metres, world: a point on the rotation axis (revolute); any point on the
            slide line for prismatic; zeros for fixed.
        open_range: How far the part opens from closed: radians (revolute) or metres (prismatic),
            > 0; 0 for a fixed part.
        base_color: (3,) float RGB in [0, 1], a plausible overall colour of the part.
    """

    name: str
    mesh: trimesh.Trimesh
    joint_type: JointType
    axis: np.ndarray
    pivot: np.ndarray
    open_range: float
    base_color: np.ndarray

    def __post_init__(self) -> None:
        axis = _vec3(self.axis, "axis")
        pivot = _vec3(self.pivot, "pivot")
        color = _vec3(self.base_color, "base_color")
        if self.joint_type not in get_args(JointType):
            raise ValueError(f"part {self.name!r}: unknown joint_type {self.joint_type!r}")
        if self.joint_type == "fixed":
            if np.any(axis != 0.0) or self.open_range != 0.0:
                raise ValueError(f"fixed part {self.name!r} needs a zero axis and open_range 0")
        else:
            norm = float(np.linalg.norm(axis))
            if abs(norm - 1.0) > 1e-4:
                raise ValueError(f"part {self.name!r}: axis must be a unit vector, |axis| = {norm:.6f}")
            axis = axis / norm
            if not self.open_range > 0.0:
                raise ValueError(f"moving part {self.name!r} needs open_range > 0, got {self.open_range}")
        if np.any(color < 0.0) or np.any(color > 1.0):
            raise ValueError(f"part {self.name!r}: base_color must lie in [0, 1], got {color}")
        object.__setattr__(self, "axis", _readonly(axis))
        object.__setattr__(self, "pivot", _readonly(pivot))
        object.__setattr__(self, "base_color", _readonly(color))
        object.__setattr__(self, "open_range", float(self.open_range))


@dataclass(frozen=True, eq=False)
class ArticulatedAsset:
    """An articulated object: a fixed base and moving parts, in a normalised world pose.

    Attributes:
        name: Registry name, e.g. ``"metaworld-door"``, ``"kitchen-hingecabinet"``, ``"proc-fridge"``.
        category: One of :data:`Category`.
        parts: ``parts[0]`` is the static base (``"fixed"``); ``parts[1:]`` move.
        front: (3,) horizontal unit vector (z = 0), world: the direction from the object centre in
            which a viewer should stand to see the moving parts open (the side a door leaf swings
            into, the side a drawer is pulled to). (0, -1, 0) after placement.
        source: Provenance, e.g. ``"Meta-World (MIT) metaworld/assets/objects/assets/doorlockB.xml"``
            or ``"procedural"``.
        handle_points: (len(parts) - 1, 3) metres, world: where a hand would grasp each moving part
            in the closed state (best effort).
    """

    name: str
    category: Category
    parts: tuple[AssetPart, ...]
    front: np.ndarray
    source: str
    handle_points: np.ndarray

    def __post_init__(self) -> None:
        if self.category not in get_args(Category):
            raise ValueError(f"asset {self.name!r}: unknown category {self.category!r}")
        parts = tuple(self.parts)
        if len(parts) < 2 or parts[0].joint_type != "fixed":
            raise ValueError(f"asset {self.name!r}: needs a fixed base part 0 and at least one moving part")
        if any(part.joint_type == "fixed" for part in parts[1:]):
            raise ValueError(f"asset {self.name!r}: parts[1:] must be revolute or prismatic")
        front = _vec3(self.front, "front")
        if abs(front[2]) > _UNIT_TOL or abs(np.linalg.norm(front) - 1.0) > 1e-4:
            raise ValueError(f"asset {self.name!r}: front must be a horizontal unit vector, got {front}")
        handles = np.asarray(self.handle_points, dtype=np.float64)
        if handles.shape != (len(parts) - 1, 3):
            raise ValueError(
                f"asset {self.name!r}: handle_points must be ({len(parts) - 1}, 3), got {handles.shape}"
            )
        object.__setattr__(self, "parts", parts)
        object.__setattr__(self, "front", _readonly(front / np.linalg.norm(front)))
        object.__setattr__(self, "handle_points", _readonly(handles))

    @property
    def num_moving(self) -> int:
        """Number of moving parts, ``len(parts) - 1``."""
        return len(self.parts) - 1

    def part_transform(self, part_index: int, opening: float) -> np.ndarray:
        """Rigid motion of a part from its closed pose to the pose opened by ``opening``.

        Args:
            part_index: Index into :attr:`parts` (0 is the fixed base).
            opening: Radians (revolute) or metres (prismatic) along the opening direction; 0 is
                closed and ``open_range`` fully open. Values outside that interval extrapolate.

        Returns:
            (4, 4) float64 ``closed2opened`` transform in world coordinates: rotation by ``+opening``
            about ``(pivot, axis)`` (revolute), translation by ``opening * axis`` (prismatic), the
            identity for the fixed base.
        """
        part = self.parts[part_index]
        if part.joint_type == "revolute":
            return trimesh.transformations.rotation_matrix(float(opening), part.axis, part.pivot)
        transform = np.eye(4)
        if part.joint_type == "prismatic":
            transform[:3, 3] = float(opening) * part.axis
        return transform

    def posed_mesh(self, part_index: int, opening: float) -> trimesh.Trimesh:
        """A copy of a part's mesh moved by :meth:`part_transform` (world coordinates, metres)."""
        mesh = self.parts[part_index].mesh.copy()
        mesh.apply_transform(self.part_transform(part_index, opening))
        return mesh

    def handle_point(self, part_index: int, opening: float) -> np.ndarray:
        """(3,) world position of a moving part's handle point at ``opening`` (``part_index`` >= 1)."""
        if part_index < 1:
            raise ValueError("the fixed base has no handle point")
        transform = self.part_transform(part_index, opening)
        return transform[:3, :3] @ self.handle_points[part_index - 1] + transform[:3, 3]


def _vec3(value: np.ndarray, what: str) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64).reshape(-1)
    if array.shape != (3,) or not np.all(np.isfinite(array)):
        raise ValueError(f"{what} must be a finite (3,) vector, got {value!r}")
    return array


def _readonly(array: np.ndarray) -> np.ndarray:
    array = np.array(array, dtype=np.float64)
    array.flags.writeable = False
    return array


# ---------------------------------------------------------------------------------------------------
# Mesh helpers shared with the procedural builders
# ---------------------------------------------------------------------------------------------------


def grid_box(
    extents: np.ndarray,
    center: np.ndarray,
    color: np.ndarray,
    max_edge: float = MAX_EDGE_M,
    rotation: np.ndarray | None = None,
) -> trimesh.Trimesh:
    """Axis-aligned box whose six faces are regular grids of small triangles.

    Unlike midpoint subdivision (which splits every edge of a face as often as its longest edge
    needs), a per-face grid keeps thin panels cheap: a 1.6 m × 18 mm edge face gets 32 × 1 cells.

    Args:
        extents: (3,) full side lengths in metres, in the box frame.
        center: (3,) box centre, world (metres).
        color: (3,) RGB in [0, 1] written as face colours.
        max_edge: Longest triangle edge in metres (cell diagonals included).
        rotation: Optional (3, 3) box-to-world rotation; identity if None.

    Returns:
        Box mesh in world coordinates, outward-facing triangles, duplicated seam vertices merged.
    """
    half = 0.5 * np.asarray(extents, dtype=np.float64)
    counts = _grid_counts(2.0 * half, max_edge)
    vertices, faces = [], []
    offset = 0
    for normal_axis in range(3):
        u_axis, v_axis = (normal_axis + 1) % 3, (normal_axis + 2) % 3
        u_lin = np.linspace(-half[u_axis], half[u_axis], counts[u_axis] + 1)
        v_lin = np.linspace(-half[v_axis], half[v_axis], counts[v_axis] + 1)
        uu, vv = np.meshgrid(u_lin, v_lin, indexing="ij")
        nu, nv = uu.shape
        idx = np.arange(nu * nv).reshape(nu, nv)
        # (u, v, n) is a right-handed cyclic triple, so (a, b, c) below winds counter-clockwise
        # about +n; the -n face reuses the grid with the winding flipped.
        quads_a, quads_b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
        quads_c, quads_d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
        tris = np.concatenate(
            [np.stack([quads_a, quads_b, quads_c], 1), np.stack([quads_a, quads_c, quads_d], 1)]
        )
        for sign in (1.0, -1.0):
            pts = np.zeros((nu * nv, 3))
            pts[:, u_axis], pts[:, v_axis] = uu.ravel(), vv.ravel()
            pts[:, normal_axis] = sign * half[normal_axis]
            vertices.append(pts)
            faces.append((tris if sign > 0 else tris[:, ::-1]) + offset)
            offset += len(pts)
    verts = np.concatenate(vertices)
    if rotation is not None:
        verts = verts @ np.asarray(rotation, dtype=np.float64).T
    verts = verts + np.asarray(center, dtype=np.float64)
    faces_arr = np.concatenate(faces)
    return trimesh.Trimesh(verts, faces_arr, face_colors=_rgba8(color, len(faces_arr)), process=True)


def _grid_counts(lengths: np.ndarray, max_edge: float) -> np.ndarray:
    """Fewest cells per box axis such that every face's cell diagonal (its longest edge) <= max_edge.

    One count per axis (not per face) keeps the grids of adjacent faces matching along the box
    edges, so the box stays watertight.
    """
    lengths = np.asarray(lengths, dtype=np.float64)
    counts = np.maximum(1, np.ceil(lengths / max_edge - 1e-9)).astype(int)
    while True:
        cell = lengths / counts
        too_long = [
            (a, b)
            for a, b in ((0, 1), (1, 2), (2, 0))
            if cell[a] ** 2 + cell[b] ** 2 > max_edge**2 * (1 + 1e-9)
        ]
        if not too_long:
            return counts
        a, b = too_long[0]
        counts[a if cell[a] >= cell[b] else b] += 1


def subdivide_mesh(mesh: trimesh.Trimesh, max_edge: float = MAX_EDGE_M) -> trimesh.Trimesh:
    """Split triangles (midpoint subdivision) until no edge is longer than ``max_edge`` metres.

    Face colours are carried over to the child triangles.
    """
    if len(mesh.faces) == 0 or mesh.edges_unique_length.max() <= max_edge:
        return mesh
    face_rgba = np.asarray(mesh.visual.face_colors)
    vertices, faces, index = trimesh.remesh.subdivide_to_size(
        mesh.vertices, mesh.faces, max_edge=max_edge, max_iter=12, return_index=True
    )
    return trimesh.Trimesh(vertices, faces, face_colors=face_rgba[index], process=False)


def _rgba8(color: np.ndarray, count: int) -> np.ndarray:
    rgba = np.append(np.clip(np.asarray(color, dtype=np.float64), 0.0, 1.0), 1.0)
    return np.tile(np.round(rgba * 255.0).astype(np.uint8), (count, 1))


def base_overlap_fraction(
    asset: ArticulatedAsset, part_index: int, opening: float, shrink: float = 0.05
) -> float:
    """Fraction of a moving part's vertices inside the base's (shrunk) bounding box at ``opening``.

    A cheap, ray-free interpenetration proxy: a part opening the wrong way swings or slides into the
    base's volume, so this fraction grows. The base box is shrunk by ``shrink`` times its extent on
    every side so vertices resting on the base's outer faces do not count.

    Args:
        asset: The asset.
        part_index: Moving part index (>= 1).
        opening: Radians or metres, as in :meth:`ArticulatedAsset.part_transform`.
        shrink: Relative inset of the base box per side.

    Returns:
        Fraction in [0, 1].
    """
    low, high = asset.parts[0].mesh.bounds
    inset = shrink * (high - low)
    verts = asset.posed_mesh(part_index, opening).vertices
    inside = np.all((verts > low + inset) & (verts < high - inset), axis=1)
    return float(inside.mean())


# ---------------------------------------------------------------------------------------------------
# Placement
# ---------------------------------------------------------------------------------------------------


def _transform_asset(asset: ArticulatedAsset, world2placed: np.ndarray) -> ArticulatedAsset:
    """Apply a rigid (4, 4) transform to every mesh, axis, pivot, handle point and ``front``."""
    rot, trans = world2placed[:3, :3], world2placed[:3, 3]
    parts = []
    for part in asset.parts:
        mesh = part.mesh.copy()
        mesh.apply_transform(world2placed)
        parts.append(
            dataclasses.replace(part, mesh=mesh, axis=rot @ part.axis, pivot=rot @ part.pivot + trans)
        )
    front = rot @ asset.front
    front[2] = 0.0  # only z-rotations are applied; drop round-off so the z = 0 check holds
    handles = asset.handle_points @ rot.T + trans
    return dataclasses.replace(asset, parts=tuple(parts), front=front, handle_points=handles)


def place_asset(asset: ArticulatedAsset) -> ArticulatedAsset:
    """Return ``asset`` in the normalised pose (closed state decides).

    Turns the asset about z so that ``front`` becomes (0, -1, 0), then shifts it so that the
    horizontal bounding-box centre of the whole object is at x = y = 0 and its lowest point at z = 0.
    Fixed parts' zero axes and pivots are left at zero.
    """
    # Rotation about z taking the (horizontal) front direction onto -y.
    yaw = -np.pi / 2.0 - np.arctan2(asset.front[1], asset.front[0])
    turn = trimesh.transformations.rotation_matrix(yaw, [0.0, 0.0, 1.0])
    turned = _transform_asset(asset, turn)
    verts = np.concatenate([part.mesh.vertices for part in turned.parts])
    low, high = verts.min(axis=0), verts.max(axis=0)
    shift = np.eye(4)
    shift[:3, 3] = [-(low[0] + high[0]) / 2.0, -(low[1] + high[1]) / 2.0, -low[2]]
    placed = _transform_asset(turned, shift)
    base = dataclasses.replace(placed.parts[0], axis=np.zeros(3), pivot=np.zeros(3))
    return dataclasses.replace(placed, parts=(base, *placed.parts[1:]), front=np.array([0.0, -1.0, 0.0]))


# ---------------------------------------------------------------------------------------------------
# MuJoCo assets
# ---------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _OpeningJoint:
    """How one MJCF joint opens: its name (or index when unnamed) and which range end is closed."""

    joint: str | int
    closed_end: Literal["low", "high"]
    handle: tuple[Literal["site", "geom"], str]


@dataclass(frozen=True)
class _MujocoSpec:
    name: str
    category: Category
    package: Literal["metaworld", "gymnasium_robotics"]
    object_file: str  # file with the bodies (the `<body>` tree)
    dependency_file: str  # file with assets/defaults
    joints: tuple[_OpeningJoint, ...]
    front: tuple[float, float, float]  # in the MJCF frame


# Verified against the XML: all parts open towards the MJCF -y side (Meta-World puts the robot
# there; the kitchen's doors face -y). "closed_end" follows the joint ranges: the laptop lid is
# upright at q = 0 and shut at q = 1.57, every other asset is closed at q = 0.
_MUJOCO_SPECS: dict[str, _MujocoSpec] = {
    "metaworld-door": _MujocoSpec(
        "metaworld-door",
        "door",
        "metaworld",
        "doorlockB.xml",
        "doorlock_dependencies.xml",
        (_OpeningJoint("doorjoint", "high", ("geom", "handle")),),
        (0.0, -1.0, 0.0),
    ),
    "metaworld-drawer": _MujocoSpec(
        "metaworld-drawer",
        "drawer",
        "metaworld",
        "drawer.xml",
        "drawer_dependencies.xml",
        (_OpeningJoint("goal_slidey", "high", ("geom", "objGeom")),),
        (0.0, -1.0, 0.0),
    ),
    "metaworld-laptop": _MujocoSpec(
        "metaworld-laptop",
        "laptop",
        "metaworld",
        "laptop.xml",
        "laptop_dependencies.xml",
        (_OpeningJoint(0, "high", ("site", "laptop_site")),),
        (0.0, -1.0, 0.0),
    ),
    "kitchen-microwave": _MujocoSpec(
        "kitchen-microwave",
        "microwave",
        "gymnasium_robotics",
        "microwave_chain.xml",
        "microwave_asset.xml",
        (_OpeningJoint("microwave", "high", ("site", "microhandle_site")),),
        (0.0, -1.0, 0.0),
    ),
    "kitchen-hingecabinet": _MujocoSpec(
        "kitchen-hingecabinet",
        "two_door_cabinet",
        "gymnasium_robotics",
        "hingecabinet_chain.xml",
        "hingecabinet_asset.xml",
        (
            _OpeningJoint("left_hinge_cabinet", "high", ("site", "hinge_site1")),
            _OpeningJoint("right_hinge_cabinet", "low", ("site", "hinge_site2")),
        ),
        (0.0, -1.0, 0.0),
    ),
    "kitchen-slidecabinet": _MujocoSpec(
        "kitchen-slidecabinet",
        "slide_cabinet",
        "gymnasium_robotics",
        "slidecabinet_chain.xml",
        "slidecabinet_asset.xml",
        (_OpeningJoint("slide_cabinet", "low", ("site", "slide_site")),),
        (0.0, -1.0, 0.0),
    ),
}

_LICENSES = {"metaworld": "Meta-World (MIT)", "gymnasium_robotics": "Gymnasium-Robotics (Apache-2.0)"}


def _package_root(package: str) -> Path:
    """Folder of an installed package, found without importing it (metaworld pins an old mujoco)."""
    spec = importlib.util.find_spec(package)
    if spec is None or not spec.submodule_search_locations:
        raise AssetPackageMissingError(
            f"the asset files need the package {package!r}, which is not installed; "
            f"install the asset packages with: {INSTALL_HINT}"
        )
    return Path(list(spec.submodule_search_locations)[0])


def _asset_folder(spec: _MujocoSpec) -> tuple[Path, Path, Path, str]:
    """(folder of the XML files, meshdir, texturedir, source prefix) for an asset.

    The mesh and texture paths inside the XML are relative to the directory the upstream env XMLs
    set: Meta-World's ``sawyer_xyz`` envs resolve ``../objects/meshes/...``; the kitchen model sets
    ``meshdir="../franka_assets/meshes"`` and ``texturedir="textures"`` next to ``kitchen_assets``.
    """
    root = _package_root(spec.package)
    if spec.package == "metaworld":
        assets = root / "assets"
        folder, meshdir, texdir = assets / "objects" / "assets", assets / "sawyer_xyz", assets / "sawyer_xyz"
        prefix = "metaworld/assets/objects/assets"
    else:
        kitchen = root / "envs" / "assets" / "kitchen_franka"
        folder = kitchen / "kitchen_assets" / "item_assets"
        meshdir, texdir = kitchen / "franka_assets" / "meshes", kitchen / "kitchen_assets" / "textures"
        prefix = "gymnasium_robotics/envs/assets/kitchen_franka/kitchen_assets/item_assets"
    for path in (folder / spec.object_file, folder / spec.dependency_file, meshdir):
        if not path.exists():
            raise AssetPackageMissingError(
                f"{path} is missing from the installed {spec.package!r} (another version?); "
                f"install the pinned asset packages with: {INSTALL_HINT}"
            )
    return folder, meshdir, texdir, prefix


def _compile_model(spec: _MujocoSpec) -> mujoco.MjModel:
    """Compile the asset alone through a small wrapper world XML written to a temporary folder."""
    import mujoco

    folder, meshdir, texdir, _ = _asset_folder(spec)
    # The wrapper mirrors the upstream env XMLs: defaults/assets first, then the body tree inside a
    # plain world body. Absolute include paths let the wrapper live anywhere.
    wrapper = (
        '<mujoco model="arthoi_asset">\n'
        f'  <compiler angle="radian" meshdir="{meshdir}" texturedir="{texdir}"/>\n'
        f'  <include file="{folder / spec.dependency_file}"/>\n'
        "  <worldbody>\n"
        '    <body name="arthoi_asset_root">\n'
        f'      <include file="{folder / spec.object_file}"/>\n'
        "    </body>\n"
        "  </worldbody>\n"
        "</mujoco>\n"
    )
    with tempfile.TemporaryDirectory(prefix="arthoi_asset_") as tmp:
        path = Path(tmp) / "world.xml"
        path.write_text(wrapper)
        return mujoco.MjModel.from_xml_path(str(path))


def _geom_color(model: mujoco.MjModel, geom: int) -> np.ndarray:
    """(3,) RGB of a geom: material rgba (times the mean texture colour if textured), else geom rgba."""
    mat = int(model.geom_matid[geom])
    if mat < 0:
        return np.array(model.geom_rgba[geom, :3], dtype=np.float64)
    rgb = np.array(model.mat_rgba[mat, :3], dtype=np.float64)
    tex = int(model.mat_texid[mat, 1])  # mjTEXROLE_RGB
    if tex >= 0 and model.tex_nchannel[tex] >= 3:
        size = int(model.tex_width[tex] * model.tex_height[tex] * model.tex_nchannel[tex])
        data = model.tex_data[model.tex_adr[tex] : model.tex_adr[tex] + size]
        texels = np.asarray(data, dtype=np.float64).reshape(-1, model.tex_nchannel[tex])[:, :3]
        rgb = rgb * texels.mean(axis=0) / 255.0
    return np.clip(rgb, 0.0, 1.0)


def _geom_local_mesh(model: mujoco.MjModel, geom: int) -> trimesh.Trimesh | None:
    """A visual geom's surface in its own geom frame (None for planes, height fields, SDFs)."""
    import mujoco

    geom_type = int(model.geom_type[geom])
    size = np.asarray(model.geom_size[geom], dtype=np.float64)
    color = _geom_color(model, geom)
    types = mujoco.mjtGeom
    if geom_type == types.mjGEOM_MESH:
        mesh_id = int(model.geom_dataid[geom])
        vert_start, vert_count = model.mesh_vertadr[mesh_id], model.mesh_vertnum[mesh_id]
        face_start, face_count = model.mesh_faceadr[mesh_id], model.mesh_facenum[mesh_id]
        # Vertices are stored re-centred on the mesh's inertial frame, which is the geom frame.
        vertices = np.array(model.mesh_vert[vert_start : vert_start + vert_count], dtype=np.float64)
        faces = np.array(model.mesh_face[face_start : face_start + face_count], dtype=np.int64)
        mesh = trimesh.Trimesh(vertices, faces, process=False)
    elif geom_type == types.mjGEOM_BOX:
        return grid_box(2.0 * size, np.zeros(3), color)
    elif geom_type == types.mjGEOM_CYLINDER:
        mesh = trimesh.creation.cylinder(radius=size[0], height=2.0 * size[1], sections=24)
    elif geom_type == types.mjGEOM_CAPSULE:
        mesh = trimesh.creation.capsule(height=2.0 * size[1], radius=size[0], count=[24, 12])
    elif geom_type == types.mjGEOM_SPHERE:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    elif geom_type == types.mjGEOM_ELLIPSOID:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        mesh.apply_scale(size)
    else:
        return None
    mesh.visual.face_colors = _rgba8(color, len(mesh.faces))
    return subdivide_mesh(mesh)


def _build_mujoco_asset(spec: _MujocoSpec) -> ArticulatedAsset:
    import mujoco

    model = _compile_model(spec)
    data = mujoco.MjData(model)
    joint_ids: list[int] = []
    closed_q: list[float] = []
    signs: list[float] = []
    for opening in spec.joints:
        if isinstance(opening.joint, int):
            joint = opening.joint
        else:
            joint = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, opening.joint)
            if joint < 0:
                raise DatasetError(f"{spec.name}: joint {opening.joint!r} not found in {spec.object_file}")
        low, high = (float(v) for v in model.jnt_range[joint])
        if not high > low:
            raise DatasetError(f"{spec.name}: joint {opening.joint!r} has no range")
        joint_ids.append(joint)
        closed_q.append(high if opening.closed_end == "high" else low)
        # The part opens towards the other end of the range; flipping the axis when that means
        # decreasing q makes a positive opening always the valid direction.
        signs.append(-1.0 if opening.closed_end == "high" else 1.0)

    # Every other joint (latches, locks) is held at its reference value.
    data.qpos[:] = model.qpos0
    for joint, q in zip(joint_ids, closed_q, strict=True):
        data.qpos[model.jnt_qposadr[joint]] = q
    mujoco.mj_kinematics(model, data)

    joint_to_part = {joint: index + 1 for index, joint in enumerate(joint_ids)}

    def part_of_body(body: int) -> int:
        # Nearest ancestor body that carries one of the opening joints decides the part.
        while body > 0:
            start = model.body_jntadr[body]
            for joint in range(start, start + model.body_jntnum[body]):
                if joint in joint_to_part:
                    return joint_to_part[joint]
            body = model.body_parentid[body]
        return 0

    part_meshes: list[list[trimesh.Trimesh]] = [[] for _ in range(len(joint_ids) + 1)]
    part_colors: list[list[tuple[np.ndarray, float]]] = [[] for _ in range(len(joint_ids) + 1)]
    for geom in range(model.ngeom):
        if model.geom_group[geom] >= 3:  # groups 3+ hold the collision-only geoms in these assets
            continue
        local = _geom_local_mesh(model, geom)
        if local is None:
            continue
        geom2world = np.eye(4)
        geom2world[:3, :3] = data.geom_xmat[geom].reshape(3, 3)
        geom2world[:3, 3] = data.geom_xpos[geom]
        local.apply_transform(geom2world)
        part = part_of_body(int(model.geom_bodyid[geom]))
        part_meshes[part].append(local)
        part_colors[part].append((_geom_color(model, geom), float(local.area)))

    _, _, _, prefix = _asset_folder(spec)
    parts = []
    handles = []
    for index in range(len(joint_ids) + 1):
        if not part_meshes[index]:
            raise DatasetError(f"{spec.name}: part {index} has no visual geoms")
        mesh = trimesh.util.concatenate(part_meshes[index])
        colors = np.array([c for c, _ in part_colors[index]])
        areas = np.array([a for _, a in part_colors[index]])
        color = (colors * areas[:, None]).sum(axis=0) / areas.sum()  # area-weighted: the look at a glance
        if index == 0:
            parts.append(AssetPart("base", mesh, "fixed", np.zeros(3), np.zeros(3), 0.0, color))
            continue
        joint = joint_ids[index - 1]
        low, high = model.jnt_range[joint]
        is_hinge = model.jnt_type[joint] == mujoco.mjtJoint.mjJNT_HINGE
        if not is_hinge and model.jnt_type[joint] != mujoco.mjtJoint.mjJNT_SLIDE:
            raise DatasetError(f"{spec.name}: joint {joint} is neither a hinge nor a slide")
        axis = signs[index - 1] * np.array(data.xaxis[joint], dtype=np.float64)
        body_name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.jnt_bodyid[joint]))
        parts.append(
            AssetPart(
                name=body_name or f"part{index}",
                mesh=mesh,
                joint_type="revolute" if is_hinge else "prismatic",
                axis=axis / np.linalg.norm(axis),
                pivot=np.array(data.xanchor[joint], dtype=np.float64),
                open_range=float(high - low),
                base_color=color,
            )
        )
        kind, handle_name = spec.joints[index - 1].handle
        obj = mujoco.mjtObj.mjOBJ_SITE if kind == "site" else mujoco.mjtObj.mjOBJ_GEOM
        handle_id = mujoco.mj_name2id(model, obj, handle_name)
        if handle_id < 0:
            raise DatasetError(f"{spec.name}: handle {kind} {handle_name!r} not found")
        handles.append((data.site_xpos if kind == "site" else data.geom_xpos)[handle_id].copy())

    asset = ArticulatedAsset(
        name=spec.name,
        category=spec.category,
        parts=tuple(parts),
        front=np.array(spec.front),
        source=f"{_LICENSES[spec.package]} {prefix}/{spec.object_file}",
        handle_points=np.array(handles),
    )
    placed = place_asset(asset)
    for index, part in enumerate(placed.parts[1:], start=1):
        # Guard against a wrong closed end / sign (e.g. a changed upstream XML): opening the valid
        # way must not push the part into the base more than the opposite way.
        half = 0.5 * part.open_range
        if base_overlap_fraction(placed, index, half) > base_overlap_fraction(placed, index, -half):
            raise DatasetError(f"{spec.name}: part {part.name!r} opens into its base; check the joint spec")
    return placed


@functools.cache
def load_mujoco_asset(name: str) -> ArticulatedAsset:
    """Load one of the real MJCF assets (:data:`MUJOCO_ASSET_NAMES`) as an :class:`ArticulatedAsset`.

    Visual geoms (group < 3) are posed with their geom pose at the closed joint values, turned into
    triangle meshes (primitives via :mod:`trimesh.creation`), subdivided to :data:`MAX_EDGE_M` and
    merged per part; true metres are kept. Results are cached per name (they are immutable).

    Args:
        name: e.g. ``"metaworld-door"`` or ``"kitchen-hingecabinet"``.

    Returns:
        The asset in the normalised pose (see :func:`place_asset`).

    Raises:
        AssetPackageMissingError: metaworld or gymnasium_robotics is not installed.
        DatasetError: unknown name.
    """
    if name not in _MUJOCO_SPECS:
        raise DatasetError(_unknown_message(name, MUJOCO_ASSET_NAMES))
    return _build_mujoco_asset(_MUJOCO_SPECS[name])


# ---------------------------------------------------------------------------------------------------
# Registry
# ---------------------------------------------------------------------------------------------------


def make_procedural_asset(kind: ProceduralKind, rng: np.random.Generator) -> ArticulatedAsset:
    """Build a procedural asset (see :mod:`arthoi_bench.datasets.synth_artic.procedural` for sizes).

    Args:
        kind: One of :data:`PROCEDURAL_KINDS`.
        rng: Source of the random dimensions and colours; the same state gives the same asset.

    Returns:
        The asset, named ``"proc-<kind>"``, in the normalised pose.
    """
    # Imported here because procedural.py builds on this module's data model.
    from arthoi_bench.datasets.synth_artic.procedural import build_procedural_asset

    return build_procedural_asset(kind, rng)


def list_assets() -> list[str]:
    """Names accepted by :func:`load_asset`: the six MuJoCo assets, then ``"proc-<kind>"``."""
    return [*MUJOCO_ASSET_NAMES, *(f"proc-{kind}" for kind in PROCEDURAL_KINDS)]


def load_asset(name: str, rng: np.random.Generator | None = None) -> ArticulatedAsset:
    """Load an asset by registry name.

    Args:
        name: One of :func:`list_assets`.
        rng: Used by procedural assets only; None means ``np.random.default_rng(0)``.

    Returns:
        The asset in the normalised pose. MuJoCo assets are cached and shared: do not mutate them.

    Raises:
        DatasetError: unknown name (with a suggestion).
        AssetPackageMissingError: the package that ships a MuJoCo asset is missing.
    """
    if name in _MUJOCO_SPECS:
        return load_mujoco_asset(name)
    if name.startswith("proc-") and name[len("proc-") :] in PROCEDURAL_KINDS:
        return make_procedural_asset(name[len("proc-") :], np.random.default_rng(0) if rng is None else rng)
    raise DatasetError(_unknown_message(name, list_assets()))


def _unknown_message(name: str, known: tuple[str, ...] | list[str]) -> str:
    close = difflib.get_close_matches(name, known, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return f"unknown asset {name!r}{hint} (known: {', '.join(known)})"
