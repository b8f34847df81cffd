"""What every baseline adapter shares: the spec's refusing ``run``, file and frame checks, frame changes.

An adapter converts one sample's native output of another method (a folder of its files) into an
:class:`~arthoi_bench.api.result.HOIResult` on the dataset sample's canonical object. The conversions
are the toolkit's own (docs/conventions.md, docs/baselines.md):

- y-up → z-up with :data:`arthoi_bench.body.conversion.Y_UP_TO_Z_UP` (points, object transforms) and
  :meth:`~arthoi_bench.body.smplx_model.SMPLXBody.params_from_y_up` (SMPL-X root parameters);
- camera → world with the sample's ``world2cam`` (OpenCV axes); PyTorch3D camera axes (x left, y up,
  z forward) → OpenCV with :data:`PYTORCH3D_TO_OPENCV`;
- an object pose ``object2world[t]`` becomes the canonical motion ``W M_t M_0⁻¹ W⁻¹``
  (:func:`canonical_motion`): canonical = the object in frame 0, so frame 0 is the identity.

Only numpy and light toolkit modules are imported here (``arthoi-bench ls methods`` imports the specs).
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from arthoi_bench.api.errors import UserError, ValidationError
from arthoi_bench.api.method import Ablation, MethodSpec
from arthoi_bench.api.result import HOIResult, HumanMotion, JointEstimate, ObjectMotion
from arthoi_bench.api.sample import Sample
from arthoi_bench.api.validation import check_array, check_rigid
from arthoi_bench.body.conversion import Y_UP_TO_Z_UP
from arthoi_bench.geometry.rotations import invert_transform, make_transform

#: PyTorch3D camera axes (x left, y up, z forward) → OpenCV camera axes (x right, y down, z forward).
PYTORCH3D_TO_OPENCV = np.diag([-1.0, -1.0, 1.0])
#: The 4 × 4 y-up → z-up change of world frame (a +90° rotation about x).
Y_UP_TO_Z_UP_4X4 = make_transform(Y_UP_TO_Z_UP, np.zeros(3))
#: SMPL-X vertices smplx's ``VertexJointSelector`` takes the heels and big toes from, in canonical order
#: (left_heel, right_heel, left_big_toe, right_big_toe): CANONICAL_JOINTS 24–27.
SMPLX_FOOT_VERTICES: tuple[int, ...] = (8846, 8635, 5770, 8463)
SMPLX_N_VERTICES = 10475
#: The one ablation of an adapter: what the method wrote, converted.
IMPORTED = "imported"


class BaselineAdapter:
    """The ``run`` of an adapter's :class:`MethodSpec`: refuses to run, converts with :meth:`import_sample`.

    Implements :class:`arthoi_bench.cli.importing.NativeImporter`.

    Args:
        name: the spec name (``arthoi-bench import --from NAME``).
        version: the adapter version, recorded in the run config; bump it when a conversion changes.
        read: ``read(folder, sample, config) -> HOIResult``, the conversion of one sample folder.
        layout: one line naming the native files, for messages.
    """

    def __init__(
        self, name: str, version: str, read: Callable[[Path, Sample, Any], HOIResult], layout: str
    ) -> None:
        self.name = name
        self.version = version
        self.layout = layout
        self._read = read

    def __call__(self, sample: Sample, config: Any, ctx: Any) -> HOIResult:
        """Refuse: an adapter converts another method's files, it does not run on a video."""
        raise UserError(
            f"method '{self.name}' is an adapter of another method's outputs ({self.layout}); convert "
            f"them with `arthoi-bench import --from {self.name} PATH --dataset D` (docs/baselines.md)"
        )

    def import_sample(self, folder: Path, sample: Sample, config: Any) -> HOIResult:
        """Convert the native files in ``folder`` into a result for ``sample`` (checked, not yet saved)."""
        folder = Path(folder)
        if not folder.is_dir():
            raise UserError(f"{folder}: no such folder (the {self.name} output of sample '{sample.id}')")
        result = self._read(folder, sample, config)
        result.validate(where=str(folder), n_points=len(sample.canonical_object.points))
        return result

    def source_digest(self, folder: Path) -> str:
        """Content hash of every file under ``folder`` (names and bytes, sorted): what was imported."""
        digest = hashlib.sha256()
        for path in sorted(p for p in Path(folder).rglob("*") if p.is_file()):
            digest.update(str(path.relative_to(folder)).encode() + b"\0")
            digest.update(path.read_bytes())
        return digest.hexdigest()[:16]


def adapter_spec(
    adapter: BaselineAdapter,
    description: str,
    config_cls: type,
    capabilities: Sequence[str],
    reference: str,
    uses_ground_truth: tuple[str, ...] = (),
) -> MethodSpec:
    """The registered :class:`MethodSpec` of an adapter (kind ``"adapter"``, one ablation ``imported``)."""
    return MethodSpec(
        name=adapter.name,
        description=description,
        config_cls=config_cls,
        run=adapter,
        ablations={IMPORTED: Ablation(f"{adapter.name}'s own outputs ({adapter.layout}), converted")},
        uses_ground_truth=uses_ground_truth,
        capabilities=frozenset(capabilities),
        kind="adapter",
        reference=reference,
    )


# ------------------------------------------------------------------------------------------ files
def find_file(folder: Path, pattern: str, what: str) -> Path:
    """The one file in ``folder`` matching the glob ``pattern``.

    Raises:
        ValidationError: none or several match (naming the folder and the pattern).
    """
    matches = sorted(p for p in Path(folder).glob(pattern) if p.is_file())
    if len(matches) != 1:
        found = ", ".join(p.name for p in matches) or "none"
        raise ValidationError(f"{folder}: expected one {what} ('{pattern}'), found {found}")
    return matches[0]


def numbered_files(folder: Path, suffix: str, what: str, n_frames: int) -> list[Path]:
    """``00000<suffix>``, ``00001<suffix>``, … in ``folder``: exactly ``n_frames`` of them, none missing.

    Raises:
        ValidationError: a gap, or a count that differs from ``n_frames`` (naming the folder).
    """
    found = {}
    for path in Path(folder).glob(f"*{suffix}"):
        stem = path.name[: -len(suffix)]
        if stem.isdigit():
            found[int(stem)] = path
    if sorted(found) != list(range(len(found))):
        missing = sorted(set(range(max(found, default=-1) + 1)) - set(found))[:5]
        raise ValidationError(f"{folder}: {what} files '*{suffix}' skip frames {missing}")
    if len(found) != n_frames:
        raise ValidationError(
            f"{folder}: {len(found)} {what} files '%05d{suffix}', the sample has {n_frames} frames"
        )
    return [found[t] for t in range(n_frames)]


def field_array(doc: Mapping[str, Any], path: Path, name: str) -> np.ndarray:
    """``doc[name]`` as a float64 array (a leading batch axis of one dropped).

    Raises:
        ValidationError: the field is missing or not numeric (naming the file and field).
    """
    if not isinstance(doc, Mapping):
        raise ValidationError(f"{path}: expected a dict of arrays, got {type(doc).__name__}")
    if name not in doc:
        raise ValidationError(f"{path}: field '{name}' is missing (found {sorted(map(str, doc))})")
    try:
        array = np.asarray(doc[name], dtype=np.float64)
    except (TypeError, ValueError):
        raise ValidationError(f"{path}: field '{name}' is not numeric ({type(doc[name]).__name__})") from None
    if array.ndim == 3 and array.shape[0] == 1:
        array = array[0]
    return array


def check_frames(path: Path, name: str, n_file: int, sample: Sample) -> None:
    """Refuse a native array whose frame count differs from the sample's.

    Raises:
        ValidationError: naming the file, the field and both counts.
    """
    if n_file != sample.n_frames:
        raise ValidationError(
            f"{path}: field '{name}' has {n_file} frames, sample '{sample.id}' has {sample.n_frames}"
        )


def check_fps(native_fps: float, sample: Sample, source: str) -> None:
    """Refuse outputs at another frame rate than the sample's video (the toolkit does not resample).

    Raises:
        UserError: naming both rates and the option to change.
    """
    if abs(native_fps - sample.fps) > 1e-6 * max(1.0, sample.fps):
        raise UserError(
            f"{source}: the output is at {native_fps:g} fps, sample '{sample.id}' at {sample.fps:g} fps; "
            "resample it to the video's rate first (or set -o fps=... if the output is at another rate)"
        )


# ------------------------------------------------------------------------------------- transforms
def canonical_motion(object2native: np.ndarray, native2world: np.ndarray | None = None) -> np.ndarray:
    """Canonical → world transforms of a rigid body from its per-frame poses in a native frame.

    ``canonical2world[t] = W M_t M_0⁻¹ W⁻¹`` with ``M_t`` = ``object2native[t]`` and ``W`` =
    ``native2world``: the canonical object is the body at frame 0 in the toolkit's world, so the object's
    own frame (and its origin) drops out and frame 0 is the identity.

    Args:
        object2native: (T, 4, 4) rigid poses of the body in the native world (or camera) frame.
        native2world: (4, 4) the native frame → the toolkit's z-up world (:data:`Y_UP_TO_Z_UP_4X4`, a
            camera's cam2world, …); None = the identity.

    Returns:
        (T, 4, 4) float64 canonical → world.
    """
    poses = np.asarray(object2native, dtype=np.float64)
    relative = poses @ invert_transform(poses[0])
    if native2world is None:
        return relative
    native2world = np.asarray(native2world, dtype=np.float64)
    return native2world @ relative @ np.linalg.inv(native2world)


def checked_poses(path: Path, name: str, poses: np.ndarray, sample: Sample, scale: float = 1.0) -> np.ndarray:
    """(T, 4, 4) rigid poses from a native file, translations scaled to metres, frame count checked.

    Raises:
        ValidationError: wrong shape, non-finite or non-rigid matrices, wrong frame count.
    """
    poses = check_array(str(path), name, np.asarray(poses, dtype=np.float64), ("T", 4, 4), "f")
    check_frames(path, name, len(poses), sample)
    poses = poses.copy()
    poses[:, :3, 3] *= scale
    check_rigid(str(path), name, poses)
    return poses


def rigid_object_motion(sample: Sample, canonical2world: np.ndarray) -> ObjectMotion:
    """One rigid part holding every canonical point (K = 1), as the ``rigid`` baseline reports it.

    The matching of :mod:`arthoi_bench.metrics.articulation` then pairs it with every GT moving part
    (synth-rigid's part 1, the object).
    """
    n_points = len(sample.canonical_object.points)
    return ObjectMotion(canonical2world[None], np.zeros(n_points, dtype=np.int64), (None,))


def moving_part_labels(folder: Path, sample: Sample, gt_part: int) -> tuple[np.ndarray, str]:
    """The moved part's canonical points: ``folder/part_labels.npy`` when present, else GT part ``gt_part``.

    Returns:
        (P,) int labels (0 base, 1 moving) and where they came from (for the result's diagnostics).
    """
    labels_file = folder / "part_labels.npy"
    if labels_file.is_file():
        return part_labels_from_file(labels_file, sample), "part_labels.npy"
    return gt_moving_part_labels(sample, gt_part, str(folder)), f"ground truth part {gt_part}"


def gt_moving_part_labels(sample: Sample, gt_part: int, source: str) -> np.ndarray:
    """(P,) labels 1 on the canonical points of GT part ``gt_part``, 0 elsewhere.

    For methods that are given the object's part segmentation with its CAD model (D3D-HOI) or are scored
    on their articulation only; their specs declare ``part_labels`` (tables mark them).

    Raises:
        UserError: the sample has no GT point labels, or part ``gt_part`` has no points.
    """
    gt = sample.ground_truth
    if gt is None or gt.point_part_labels is None:
        raise UserError(
            f"{source}: sample '{sample.id}' has no ground-truth part labels to place the part on"
        )
    labels = np.asarray(gt.point_part_labels) == gt_part
    if not labels.any():
        known = sorted(set(np.unique(gt.point_part_labels).tolist()))
        raise UserError(
            f"{source}: sample '{sample.id}' has no canonical points of part {gt_part} (parts {known})"
        )
    return labels.astype(np.int64)


def part_labels_from_file(path: Path, sample: Sample) -> np.ndarray:
    """(P,) int part labels of the canonical points from a ``.npy`` file (0 = base, 1 = moving part).

    Raises:
        ValidationError: wrong length or values.
    """
    from arthoi_bench.fileio import load_npy_restricted

    labels = check_array(str(path), "labels", np.asarray(load_npy_restricted(path)), ("P",), "iu",
                         {"P": len(sample.canonical_object.points)})  # fmt: skip
    if labels.size and (labels.min() < 0 or labels.max() > 1):
        raise ValidationError(f"{path}: field 'labels' must be 0 (base) or 1 (moving part)")
    return labels.astype(np.int64)


@dataclass(frozen=True)
class NativeJoint:
    """A one-moving-part articulation in world coordinates at frame 0.

    Attributes:
        joint_type: ``"revolute"`` or ``"prismatic"``.
        axis: (T, 3) unit axis per frame, world.
        pivot: (T, 3) a point on the axis per frame, world, metres.
        states: (T,) opening per frame (radians or metres) relative to the method's closed state.
    """

    joint_type: str
    axis: np.ndarray
    pivot: np.ndarray
    states: np.ndarray

    def part_transforms(self) -> np.ndarray:
        """(T, 4, 4) canonical → world of the moving part: ``J_t J_0⁻¹`` with ``J_t`` the joint at frame t."""
        from arthoi_bench.geometry.rotations import prismatic_transform, revolute_transform

        if self.joint_type == "revolute":
            frames = zip(self.axis, self.pivot, self.states, strict=True)
            poses = [revolute_transform(axis, pivot, state) for axis, pivot, state in frames]
        else:
            poses = [prismatic_transform(a, s) for a, s in zip(self.axis, self.states, strict=True)]
        return canonical_motion(np.stack(poses))

    def estimate(self) -> JointEstimate:
        """The joint at frame 0 (axis, pivot) with the states relative to frame 0."""
        return JointEstimate(self.joint_type, self.axis[0].copy(), self.pivot[0].copy(),
                             self.states - self.states[0])  # fmt: skip


def articulated_motion(labels: np.ndarray, joint: NativeJoint) -> ObjectMotion:
    """K = 2: part 0 the static base (identity), part 1 the moving part of ``joint``."""
    moving = joint.part_transforms()
    base = np.broadcast_to(np.eye(4), moving.shape).copy()
    return ObjectMotion(np.stack([base, moving]), labels, (None, joint.estimate()))


def unit_rows(path: Path, name: str, vectors: np.ndarray) -> np.ndarray:
    """Normalise (T, 3) axis rows; refuse zero-length ones (naming the file and field)."""
    norms = np.linalg.norm(vectors, axis=-1, keepdims=True)
    if np.any(norms < 1e-12):
        raise ValidationError(f"{path}: field '{name}' has a zero-length axis")
    return vectors / norms


# ------------------------------------------------------------------------------------------ human
def smplx_human(
    path: Path,
    doc: Mapping[str, Any],
    sample: Sample,
    gender: str,
    up_axis: str,
    betas: np.ndarray | None = None,
) -> HumanMotion:
    """SMPL-X parameters of a native file → :class:`HumanMotion` for the ``smplx[-gender]`` body model.

    Reads ``transl`` (T, 3) m, ``global_orient`` (T, 3) and ``body_pose`` (T, 63) axis-angle radians, and
    when present ``left_hand_pose`` / ``right_hand_pose`` (T, 45), ``jaw_pose`` / ``leye_pose`` /
    ``reye_pose`` (T, 3), ``expression`` (T, E). y-up parameters are converted once with
    :meth:`~arthoi_bench.body.smplx_model.SMPLXBody.params_from_y_up` (rotation about the rest pelvis),
    which needs the SMPL-X model files.

    Args:
        path: the native file (for messages).
        doc: its dict.
        sample: the sample (frame count).
        gender: ``"neutral"``, ``"male"`` or ``"female"``.
        up_axis: ``"y"`` (converted) or ``"z"`` (already the toolkit's world).
        betas: (S,) shape; None = the file's ``betas`` if any (per-frame betas are averaged), else zeros.

    Raises:
        ValidationError: missing fields, wrong shapes or frame counts (naming the file and field).
        BodyModelError: a y-up file without the SMPL-X model files.
    """
    from arthoi_bench.body.smplx_model import OPTIONAL_POSES, SMPLXBody

    sizes: dict[str, int] = {}
    params: dict[str, np.ndarray] = {}
    widths = {"transl": 3, "global_orient": 3, "body_pose": 63, **OPTIONAL_POSES, "expression": None}
    for name, width in widths.items():
        if name not in doc and name not in ("transl", "global_orient", "body_pose"):
            continue
        array = field_array(doc, path, name)
        params[name] = check_array(str(path), name, array, ("T", width), "f", sizes)
    check_frames(path, "transl", sizes["T"], sample)
    if betas is None and "betas" in doc:
        file_betas = field_array(doc, path, "betas")
        betas = file_betas.mean(axis=0) if file_betas.ndim == 2 else file_betas.reshape(-1)
    constants = {} if betas is None else {"betas": np.asarray(betas, dtype=np.float64).reshape(-1)}
    body = SMPLXBody(gender=gender)
    if up_axis == "y":
        params = body.params_from_y_up(params, constants)
    elif up_axis != "z":
        raise UserError(f"{path}: up axis must be 'y' or 'z', not {up_axis!r}")
    return HumanMotion(body.name, params, constants)


def mesh_human(
    folder: Path, vertices: np.ndarray, faces: np.ndarray, canonical_joints: np.ndarray
) -> HumanMotion:
    """A :class:`HumanMotion` for the ``"mesh"`` body model from per-frame vertices and SMPL-X-style joints.

    Canonical joints the native layout lacks (NaN: heels and big toes of CHOIS's 24 joints) are taken
    from the SMPL-X vertices smplx takes them from (:data:`SMPLX_FOOT_VERTICES`), so the mesh must have the
    SMPL-X topology (10475 vertices) for them.

    Args:
        folder: the native folder (for messages).
        vertices: (T, V, 3) metres, z-up world.
        faces: (F, 3) int.
        canonical_joints: (T, 28, 3) from :func:`~arthoi_bench.body.conversion.smplx_joints_to_canonical`.

    Raises:
        ValidationError: missing joints that the mesh cannot give.
    """
    joints = np.array(canonical_joints, dtype=np.float64)
    missing = np.flatnonzero(~np.isfinite(joints).all(axis=(0, 2)))
    foot = set(range(24, 28))
    if set(missing.tolist()) - foot:
        from arthoi_bench.body import CANONICAL_JOINTS

        names = [CANONICAL_JOINTS[j] for j in missing if j not in foot]
        raise ValidationError(f"{folder}: joints {names} are missing or not finite")
    if len(missing):
        if vertices.shape[1] != SMPLX_N_VERTICES:
            raise ValidationError(
                f"{folder}: the human meshes have {vertices.shape[1]} vertices; the heels and big toes the "
                f"joints lack are read from SMPL-X vertices, which needs the SMPL-X topology "
                f"({SMPLX_N_VERTICES} vertices)"
            )
        joints[:, 24:28] = vertices[:, list(SMPLX_FOOT_VERTICES)]
    return HumanMotion(
        "mesh",
        {"vertices": np.asarray(vertices, dtype=np.float64), "joints": joints},
        {"faces": np.asarray(faces, dtype=np.int64)},
    )


def make_result(
    sample: Sample,
    name: str,
    object_motion: ObjectMotion | None = None,
    human_motion: HumanMotion | None = None,
    diagnostics: Mapping[str, Any] | None = None,
) -> HOIResult:
    """The :class:`HOIResult` of an import (method ``name``, ablation ``imported``, the sample's frames)."""
    return HOIResult(
        sample_id=sample.id, method=name, ablation=IMPORTED, n_frames=sample.n_frames, fps=sample.fps,
        object_motion=object_motion, human_motion=human_motion, diagnostics=dict(diagnostics or {}),
    )  # fmt: skip


def camera2world(sample: Sample, camera_axes: str = "opencv") -> np.ndarray:
    """(4, 4) a native camera frame → the toolkit's world, from the sample's fixed camera.

    Args:
        sample: its ``camera.world2cam`` (OpenCV axes) places the camera.
        camera_axes: ``"opencv"`` (x right, y down, z forward) or ``"pytorch3d"`` (x left, y up, z
            forward; flipped with :data:`PYTORCH3D_TO_OPENCV`).

    Raises:
        UserError: an unknown ``camera_axes``.
    """
    flips = {"opencv": np.eye(3), "pytorch3d": PYTORCH3D_TO_OPENCV}
    if camera_axes not in flips:
        raise UserError(f"camera axes must be one of {sorted(flips)}, not {camera_axes!r}")
    return invert_transform(np.asarray(sample.camera.world2cam, np.float64)) @ make_transform(
        flips[camera_axes], np.zeros(3)
    )
