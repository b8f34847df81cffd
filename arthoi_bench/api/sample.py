"""The Sample contract: one monocular video with its inputs and (optionally) ground truth.

Frames and units follow docs/conventions.md: world z-up in metres, OpenCV camera, pixel centres at
integer coordinates, time-major arrays. The **canonical object** is the object as it stands in frame 0,
in world coordinates; every part transform maps canonical (frame-0) points to world points at frame t,
so all transforms are the identity at t = 0.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from arthoi_bench.api.errors import ValidationError
from arthoi_bench.api.validation import check_array, check_rigid

JointType = Literal["fixed", "revolute", "prismatic"]
JOINT_TYPES: tuple[str, ...] = ("fixed", "revolute", "prismatic")

#: Ground-truth fields a method may declare it reads (3D supervision); everything else stays withheld.
GT_FIELDS: tuple[str, ...] = (
    "depth",
    "part_masks",
    "part_transforms",
    "joints",
    "part_labels",
    "human_motion",
    "contact_frames",
)


@dataclass(frozen=True)
class Camera:
    """A fixed pinhole camera.

    Attributes:
        K: (3, 3) intrinsics in pixels.
        world2cam: (4, 4) extrinsics, world → OpenCV camera (x right, y down, z forward).
        width: image width in pixels.
        height: image height in pixels.
    """

    K: np.ndarray
    world2cam: np.ndarray
    width: int
    height: int

    def validate(self, where: str) -> None:
        """Raise :class:`ValidationError` unless the camera is well formed."""
        check_array(where, "camera.K", self.K, (3, 3), "f")
        check_array(where, "camera.world2cam", self.world2cam, (4, 4), "f")
        check_rigid(where, "camera.world2cam", self.world2cam)
        if self.width <= 0 or self.height <= 0:
            raise ValidationError(f"{where}: camera size {self.width}x{self.height} is not positive")


@dataclass(frozen=True)
class Masks:
    """Per-frame observed masks (inputs; what a video segmenter would give).

    Attributes:
        object: (T, H, W) bool, the whole articulated object (all parts).
        human: (T, H, W) bool, or None when no human is in the video.
    """

    object: np.ndarray
    human: np.ndarray | None = None


@dataclass(frozen=True)
class CanonicalObject:
    """Object geometry in its frame-0 state, world frame, without part labels.

    Attributes:
        vertices: (V, 3) float, metres.
        faces: (F, 3) int vertex indices.
        vertex_colors: (V, 3) uint8 RGB.
        points: (P, 3) float, surface samples (metres) — methods label these with parts.
        point_colors: (P, 3) uint8 RGB of the surface texture at each point.
        point_normals: (P, 3) float unit outward normals.
    """

    vertices: np.ndarray
    faces: np.ndarray
    vertex_colors: np.ndarray
    points: np.ndarray
    point_colors: np.ndarray
    point_normals: np.ndarray

    def validate(self, where: str) -> None:
        """Raise :class:`ValidationError` on wrong shapes, dtypes, NaNs or out-of-range faces."""
        sizes: dict[str, int] = {}
        check_array(where, "canonical_object.vertices", self.vertices, ("V", 3), "f", sizes)
        check_array(where, "canonical_object.faces", self.faces, (None, 3), "iu", sizes)
        check_array(where, "canonical_object.vertex_colors", self.vertex_colors, ("V", 3), "u", sizes)
        check_array(where, "canonical_object.points", self.points, ("P", 3), "f", sizes)
        check_array(where, "canonical_object.point_colors", self.point_colors, ("P", 3), "u", sizes)
        check_array(where, "canonical_object.point_normals", self.point_normals, ("P", 3), "f", sizes)
        if len(self.faces) and (self.faces.min() < 0 or self.faces.max() >= len(self.vertices)):
            raise ValidationError(f"{where}: field 'canonical_object.faces' indexes outside the vertices")
        if len(self.points) == 0:
            raise ValidationError(f"{where}: field 'canonical_object.points' is empty")

    def vertex_parts(self, point_labels: np.ndarray) -> np.ndarray:
        """(V,) int part of each mesh vertex: the part of its nearest labelled point.

        Methods label :attr:`points`, not vertices; this is the one place the labels move to the mesh
        (the metrics pose the mesh with it, Stage II's mesh collision uses the same parts).

        Args:
            point_labels: (P,) int part of each point.
        """
        from scipy.spatial import cKDTree

        _, nearest = cKDTree(self.points).query(self.vertices)
        return np.asarray(point_labels)[nearest].astype(np.int64)


@dataclass(frozen=True)
class Scene:
    """Static scene: the floor plane ``z = floor_height`` (z-up) and an optional mesh (world, metres)."""

    floor_height: float = 0.0
    mesh_vertices: np.ndarray | None = None
    mesh_faces: np.ndarray | None = None


@dataclass(frozen=True)
class PosePrior:
    """Initial human estimate of a monocular estimator (e.g. GVHMR).

    Attributes:
        body_model: registered body-model name (e.g. ``"anny"``, ``"smplx"``).
        params: per-frame body parameters, each (T, ...) float.
        foot_contacts: (T, 4) bool estimated contacts of (left ankle, left toe, right ankle, right toe).
        constants: per-sequence arrays (shape betas, a mesh body's faces), any shape.
    """

    body_model: str
    params: Mapping[str, np.ndarray]
    foot_contacts: np.ndarray | None = None
    constants: Mapping[str, np.ndarray] = field(default_factory=dict)


@dataclass(frozen=True)
class GroundTruth:
    """Ground truth, withheld from methods unless their spec declares the field.

    Part 0 is the static base; parts 1… move. All per-part arrays are indexed by part.

    Attributes:
        depth: (T, H, W) float32 camera-z depth in metres, 0 where no surface.
        part_masks: (T, H, W) uint8 labels: 0 background/other, 1 + k for part k.
        part_transforms: (K, T, 4, 4) canonical (frame 0) → world at frame t; identity at t = 0.
        joint_types: K joint types (``"fixed"`` for the base).
        joint_axes: (K, 3) unit axes in world at frame 0 (zeros for fixed).
        joint_pivots: (K, 3) a point on each axis, world at frame 0.
        joint_states: (K, T) opening from the closed state, radians or metres.
        point_part_labels: (P,) int part of each canonical surface point.
        vertex_part_labels: (V,) int part of each canonical vertex.
        part_names: K names.
        human_motion: body-model parameters per frame (``{"body_model": str, name: (T, ...)}``, plus an
            optional ``"constants"`` mapping of per-sequence arrays, e.g. Anny's ``phenotype`` (6,)), if any.
        contact_frames: (T,) bool hand–object contact, if any.
    """

    depth: np.ndarray | None = None
    part_masks: np.ndarray | None = None
    part_transforms: np.ndarray | None = None
    joint_types: tuple[str, ...] | None = None
    joint_axes: np.ndarray | None = None
    joint_pivots: np.ndarray | None = None
    joint_states: np.ndarray | None = None
    point_part_labels: np.ndarray | None = None
    vertex_part_labels: np.ndarray | None = None
    part_names: tuple[str, ...] | None = None
    human_motion: Mapping[str, Any] | None = None
    contact_frames: np.ndarray | None = None

    _FIELD_GROUPS = {
        "depth": ("depth",),
        "part_masks": ("part_masks",),
        "part_transforms": ("part_transforms",),
        "joints": ("joint_types", "joint_axes", "joint_pivots", "joint_states", "part_names"),
        "part_labels": ("point_part_labels", "vertex_part_labels", "part_names"),
        "human_motion": ("human_motion",),
        "contact_frames": ("contact_frames",),
    }

    def restrict(self, allowed: Iterable[str]) -> GroundTruth:
        """Return a copy holding only the named :data:`GT_FIELDS` groups (the rest set to None)."""
        allowed = set(allowed)
        unknown = allowed - set(GT_FIELDS)
        if unknown:
            raise ValidationError(f"unknown ground-truth fields {sorted(unknown)}; known: {list(GT_FIELDS)}")
        keep = {name for group in allowed for name in self._FIELD_GROUPS[group]}
        return GroundTruth(
            **{f.name: getattr(self, f.name) if f.name in keep else None for f in _gt_fields()}
        )

    @property
    def n_parts(self) -> int:
        """Number of parts K (base included), 0 when no articulation ground truth is held."""
        return 0 if self.part_transforms is None else int(self.part_transforms.shape[0])


def _gt_fields() -> tuple[dataclasses.Field, ...]:
    return tuple(f for f in dataclasses.fields(GroundTruth) if not f.name.startswith("_"))


@dataclass(frozen=True)
class Sample:
    """One video with inputs and optional ground truth (see module docstring for frames).

    Attributes:
        id: sample id, unique in its dataset.
        video: (T, H, W, 3) uint8 RGB frames.
        fps: frames per second.
        camera: the fixed camera.
        masks: observed object (and human) masks.
        canonical_object: object geometry in its frame-0 state, no part labels.
        prompt: text describing the interaction (may be empty for object-only videos).
        scene: floor and optional scene mesh.
        pose_prior: initial human estimate, or None when there is no human.
        ground_truth: withheld from methods by the runner (see :meth:`for_method`).
        provenance: where the sample comes from (dataset, generator version, seed, asset, licence).
    """

    id: str
    video: np.ndarray
    fps: float
    camera: Camera
    masks: Masks
    canonical_object: CanonicalObject
    prompt: str = ""
    scene: Scene = field(default_factory=Scene)
    pose_prior: PosePrior | None = None
    ground_truth: GroundTruth | None = None
    provenance: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.validate()

    @property
    def n_frames(self) -> int:
        """Number of frames T."""
        return int(self.video.shape[0])

    def validate(self) -> None:
        """Check every field's shape, dtype, finiteness and frame count; raise :class:`ValidationError`."""
        where = f"sample '{self.id}'"
        sizes: dict[str, int] = {"H": self.camera.height, "W": self.camera.width}
        self.camera.validate(where)
        check_array(where, "video", self.video, ("T", "H", "W", 3), "u", sizes)
        if self.video.shape[0] < 2:
            raise ValidationError(f"{where}: field 'video' has {self.video.shape[0]} frames, need at least 2")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise ValidationError(f"{where}: field 'fps' must be positive, got {self.fps}")
        check_array(where, "masks.object", self.masks.object, ("T", "H", "W"), "b", sizes)
        if not self.masks.object.any(axis=(1, 2)).all():
            empty = np.flatnonzero(~self.masks.object.any(axis=(1, 2)))
            raise ValidationError(f"{where}: field 'masks.object' is empty in frames {empty[:10].tolist()}")
        if self.masks.human is not None:
            check_array(where, "masks.human", self.masks.human, ("T", "H", "W"), "b", sizes)
        self.canonical_object.validate(where)
        sizes["P"] = len(self.canonical_object.points)
        sizes["V"] = len(self.canonical_object.vertices)
        if self.pose_prior is not None:
            for name, value in self.pose_prior.params.items():
                check_array(
                    where, f"pose_prior.params.{name}", value, ("T",) + (None,) * (value.ndim - 1), "f", sizes
                )
            if self.pose_prior.foot_contacts is not None:
                check_array(
                    where, "pose_prior.foot_contacts", self.pose_prior.foot_contacts, ("T", 4), "b", sizes
                )
        if self.ground_truth is not None:
            _validate_ground_truth(where, self.ground_truth, sizes)

    def for_method(self, allowed_ground_truth: Iterable[str] = ()) -> Sample:
        """The sample as a method sees it: inputs plus only the declared ground-truth fields.

        Args:
            allowed_ground_truth: names from :data:`GT_FIELDS` the method's spec declares it uses.

        Returns:
            A copy whose ``ground_truth`` is None, or restricted to the allowed fields.
        """
        allowed = tuple(allowed_ground_truth)
        gt = None if (self.ground_truth is None or not allowed) else self.ground_truth.restrict(allowed)
        return dataclasses.replace(self, ground_truth=gt)


def _validate_ground_truth(where: str, gt: GroundTruth, sizes: dict[str, int]) -> None:
    if gt.depth is not None:
        check_array(where, "ground_truth.depth", gt.depth, ("T", "H", "W"), "f", sizes)
    if gt.part_masks is not None:
        check_array(where, "ground_truth.part_masks", gt.part_masks, ("T", "H", "W"), "u", sizes)
    if gt.part_transforms is not None:
        check_array(where, "ground_truth.part_transforms", gt.part_transforms, ("K", "T", 4, 4), "f", sizes)
        check_rigid(where, "ground_truth.part_transforms", gt.part_transforms)
    if gt.joint_types is not None:
        bad = [t for t in gt.joint_types if t not in JOINT_TYPES]
        if bad:
            raise ValidationError(f"{where}: field 'ground_truth.joint_types' has unknown types {bad}")
        if "K" in sizes and len(gt.joint_types) != sizes["K"]:
            raise ValidationError(
                f"{where}: field 'ground_truth.joint_types' has {len(gt.joint_types)} entries, K={sizes['K']}"
            )
    for name in ("joint_axes", "joint_pivots"):
        if getattr(gt, name) is not None:
            check_array(where, f"ground_truth.{name}", getattr(gt, name), ("K", 3), "f", sizes)
    if gt.joint_states is not None:
        check_array(where, "ground_truth.joint_states", gt.joint_states, ("K", "T"), "f", sizes)
    if gt.point_part_labels is not None:
        check_array(where, "ground_truth.point_part_labels", gt.point_part_labels, ("P",), "iu", sizes)
    if gt.vertex_part_labels is not None:
        check_array(where, "ground_truth.vertex_part_labels", gt.vertex_part_labels, ("V",), "iu", sizes)
    if gt.contact_frames is not None:
        check_array(where, "ground_truth.contact_frames", gt.contact_frames, ("T",), "b", sizes)
