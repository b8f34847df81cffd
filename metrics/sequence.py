"""Body-model-agnostic inputs of the interaction metrics, and the helper that builds them.

Every interaction metric (smoothness, foot sliding, contact, penetration, X-CLIP rendering) takes an
:class:`InteractionSequence`: per-frame human vertices and canonical joints, the posed object mesh per
frame, the up axis, the floor and the frame rate. :func:`build_sequence` makes one from an
:class:`~arthoi_bench.api.HOIResult` and its :class:`~arthoi_bench.api.Sample`, computing the human
through the body model the result names, so every method is measured through the same body model.

Frames: world, **z-up**, metres (docs/conventions.md). A sequence declared z-up whose skeleton stands
along another axis is refused (a y-up sequence must be converted first, with :func:`y_up_to_z_up`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arthoi_bench.api import HOIResult, Sample, ValidationError
from arthoi_bench.api.validation import check_array
from arthoi_bench.body import CANONICAL_JOINTS, JOINT_INDEX, get_body_model
from arthoi_bench.body.conversion import Y_UP_TO_Z_UP, y_up_to_z_up
from arthoi_bench.geometry.rotations import apply_transform


@dataclass(frozen=True)
class InteractionSequence:
    """What the interaction metrics read, in world z-up metres.

    Attributes:
        fps: frames per second.
        human_vertices: (T, V, 3) float.
        human_faces: (F, 3) int.
        joints: (T, J, 3) float, in ``joint_names`` order.
        joint_names: J canonical names (:data:`arthoi_bench.body.CANONICAL_JOINTS` or a superset).
        object_vertices: (T, Vo, 3) float, articulated parts already posed.
        object_faces: (Fo, 3) int.
        object_normals: (T, Vo, 3) float unit vertex normals, posed.
        object_vertex_parts: (Vo,) int part of each object vertex.
        floor_height: the floor plane z = floor_height.
        up_axis: always ``"z"`` (kept explicit so converted data states it).
        scene_vertices: optional (Vs, 3) static scene mesh; scene_faces: (Fs, 3).
        gt_contact: optional (T,) bool ground-truth hand–object contact frames.
    """

    fps: float
    human_vertices: np.ndarray
    human_faces: np.ndarray
    joints: np.ndarray
    joint_names: tuple[str, ...]
    object_vertices: np.ndarray
    object_faces: np.ndarray
    object_normals: np.ndarray
    object_vertex_parts: np.ndarray
    floor_height: float = 0.0
    up_axis: str = "z"
    scene_vertices: np.ndarray | None = None
    scene_faces: np.ndarray | None = None
    gt_contact: np.ndarray | None = None

    def __post_init__(self) -> None:
        where = "interaction sequence"
        if self.up_axis != "z":
            raise ValidationError(
                f"{where}: up_axis is '{self.up_axis}'; convert to z-up with y_up_to_z_up() first"
            )
        sizes: dict[str, int] = {}
        check_array(where, "human_vertices", self.human_vertices, ("T", "V", 3), "f", sizes)
        check_array(where, "human_faces", self.human_faces, (None, 3), "iu", sizes)
        check_array(where, "joints", self.joints, ("T", "J", 3), "f", sizes)
        if len(self.joint_names) != sizes["J"]:
            raise ValidationError(f"{where}: {len(self.joint_names)} joint names for {sizes['J']} joints")
        check_array(where, "object_vertices", self.object_vertices, ("T", "Vo", 3), "f", sizes)
        check_array(where, "object_faces", self.object_faces, (None, 3), "iu", sizes)
        check_array(where, "object_normals", self.object_normals, ("T", "Vo", 3), "f", sizes)
        check_array(where, "object_vertex_parts", self.object_vertex_parts, ("Vo",), "iu", sizes)
        if self.gt_contact is not None:
            check_array(where, "gt_contact", self.gt_contact, ("T",), "b", sizes)
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise ValidationError(f"{where}: fps must be positive, got {self.fps}")
        self._check_upright(where)

    def _check_upright(self, where: str) -> None:
        """Refuse a skeleton that does not stand along +z (the usual sign of unconverted y-up data)."""
        if "pelvis" not in self.joint_names or "head" not in self.joint_names:
            return
        spine = self.joint("head") - self.joint("pelvis")
        direction = spine.mean(axis=0) / max(np.linalg.norm(spine.mean(axis=0)), 1e-9)
        if direction[2] < 0.5:
            raise ValidationError(
                f"{where}: body not upright along +z (pelvis→head {np.round(direction, 2)}); "
                "is it y-up? convert with y_up_to_z_up()"
            )

    @property
    def n_frames(self) -> int:
        """T."""
        return int(self.joints.shape[0])

    def joint(self, name: str) -> np.ndarray:
        """(T, 3) trajectory of one canonical joint."""
        try:
            return self.joints[:, self.joint_names.index(name)]
        except ValueError:
            raise ValidationError(f"interaction sequence has no joint '{name}'") from None


def pose_object(sample: Sample, result: HOIResult) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pose the canonical object mesh per frame with the result's part transforms.

    Mesh vertices take the part of their nearest labelled canonical surface point (the result labels
    points, not vertices); a result without object motion leaves the object where it stands in frame 0.

    Returns:
        vertices (T, Vo, 3), vertex normals (T, Vo, 3), vertex parts (Vo,).
    """
    import trimesh

    canonical = sample.canonical_object
    mesh = trimesh.Trimesh(canonical.vertices, canonical.faces, process=False)
    normals = np.asarray(mesh.vertex_normals, dtype=np.float64)
    vertices = np.asarray(canonical.vertices, dtype=np.float64)
    n_frames = result.n_frames
    motion = result.object_motion
    if motion is None:
        parts = np.zeros(len(vertices), np.int64)
        transforms = np.broadcast_to(np.eye(4), (1, n_frames, 4, 4))
    else:
        parts = canonical.vertex_parts(motion.point_labels)
        transforms = motion.part_transforms
    posed = np.empty((n_frames, len(vertices), 3))
    posed_normals = np.empty_like(posed)
    for k in np.unique(parts):
        sel = parts == k
        posed[:, sel] = apply_transform(transforms[k], vertices[sel][None])
        posed_normals[:, sel] = normals[sel][None] @ np.swapaxes(transforms[k, :, :3, :3], -1, -2)
    return posed, posed_normals, parts


def build_sequence(result: HOIResult, sample: Sample) -> InteractionSequence:
    """The metrics' inputs for one result: the human through its body model, the object posed per frame.

    Raises:
        ValidationError: no human motion, an unknown body model, or frame counts that disagree.
    """
    if result.human_motion is None:
        raise ValidationError(f"result for sample '{result.sample_id}' has no human motion")
    if result.n_frames != sample.n_frames:
        raise ValidationError(
            f"result for sample '{result.sample_id}' has {result.n_frames} frames, sample {sample.n_frames}"
        )
    body = get_body_model(result.human_motion.body_model)
    vertices, joints = body.forward(result.human_motion.params, result.human_motion.constants)
    object_vertices, object_normals, parts = pose_object(sample, result)
    gt = sample.ground_truth
    return InteractionSequence(
        fps=float(result.fps),
        human_vertices=np.asarray(vertices, np.float64),
        human_faces=np.asarray(body.faces(result.human_motion.constants)),
        joints=np.asarray(joints, np.float64),
        joint_names=CANONICAL_JOINTS,
        object_vertices=object_vertices,
        object_faces=np.asarray(sample.canonical_object.faces),
        object_normals=object_normals,
        object_vertex_parts=parts,
        floor_height=float(sample.scene.floor_height),
        scene_vertices=sample.scene.mesh_vertices,
        scene_faces=sample.scene.mesh_faces,
        gt_contact=None if gt is None else gt.contact_frames,
    )


__all__ = [
    "JOINT_INDEX",
    "Y_UP_TO_Z_UP",
    "InteractionSequence",
    "build_sequence",
    "pose_object",
    "y_up_to_z_up",
]
