"""Generic per-frame object poses (SAM3D + FoundationPose style pipelines, rigid results; docs/baselines.md).

Native layout of one sample folder, either of:

- ``object_pose.npz`` with ``object2world`` (T, 4, 4) the poses of one rigid object, or ``part2world``
  (K, T, 4, 4) the poses of K parts with ``point_labels`` (P,) int in [0, K) the part of each of the
  sample's canonical points (part 0 = the base); frame and units set by the options ``frame``
  (``world`` or ``camera``), ``up_axis`` and ``unit_scale``;
- ``ob_in_cam/*.txt``: FoundationPose's per-frame 4 × 4 object → camera poses (``np.savetxt``), one
  file per frame in name order, OpenCV camera axes (``frame`` is then ``camera``).

Conversion: ``canonical2world[t] = W M_t M_0⁻¹ W⁻¹`` per part with ``W`` the native frame → world (the
y-up → z-up rotation, or the sample's cam2world), so only each part's motion since frame 0 is kept and
the object's own origin drops out. A rigid object is K = 1 holding every canonical point.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from arthoi_bench.api.errors import UserError, ValidationError
from arthoi_bench.api.result import HOIResult, ObjectMotion
from arthoi_bench.api.sample import Sample
from arthoi_bench.api.validation import check_array
from arthoi_bench.fileio import load_npz
from arthoi_bench.methods.baselines.adapters.base import (
    Y_UP_TO_Z_UP_4X4,
    BaselineAdapter,
    adapter_spec,
    camera2world,
    canonical_motion,
    check_fps,
    checked_poses,
    make_result,
    rigid_object_motion,
)

NAME = "object-pose"
VERSION = "1"
NPZ = "object_pose.npz"
FOUNDATIONPOSE_DIR = "ob_in_cam"


@dataclass(frozen=True)
class ObjectPoseConfig:
    """Options of the generic object-pose import."""

    frame: Literal["world", "camera"] = field(
        default="world", metadata={"help": "frame of object_pose.npz: world, or the sample's (OpenCV) camera"}
    )
    up_axis: Literal["z", "y"] = field(default="z", metadata={"help": "up axis of a world-frame npz"})
    unit_scale: float = field(default=1.0, metadata={"help": "translations × unit_scale = metres (0.01: cm)"})
    fps: float = field(default=0.0, metadata={"help": "frame rate of the poses; 0 = the video's"})


def _native2world(sample: Sample, frame: str, up_axis: str) -> np.ndarray | None:
    if frame == "camera":
        return camera2world(sample, "opencv")
    return Y_UP_TO_Z_UP_4X4 if up_axis == "y" else None


def _foundationpose_poses(folder: Path, sample: Sample) -> np.ndarray:
    files = sorted((folder / FOUNDATIONPOSE_DIR).glob("*.txt"))
    if len(files) != sample.n_frames:
        raise ValidationError(
            f"{folder / FOUNDATIONPOSE_DIR}: {len(files)} pose files, sample '{sample.id}' has "
            f"{sample.n_frames} frames"
        )
    poses = []
    for path in files:
        try:
            poses.append(np.loadtxt(path, dtype=np.float64).reshape(4, 4))
        except ValueError as exc:
            raise ValidationError(f"{path}: not a 4 x 4 pose matrix ({exc})") from None
    return np.stack(poses)


def read_object_motion(folder: Path, sample: Sample, config: ObjectPoseConfig) -> ObjectMotion | None:
    """The object motion of a folder in this layout, or None when it holds neither file.

    Raises:
        ValidationError: malformed files (naming the file and field).
    """
    if config.fps:
        check_fps(config.fps, sample, str(folder))
    if (folder / FOUNDATIONPOSE_DIR).is_dir():
        poses = _foundationpose_poses(folder, sample)
        poses = checked_poses(folder / FOUNDATIONPOSE_DIR, "ob_in_cam", poses, sample, config.unit_scale)
        return rigid_object_motion(sample, canonical_motion(poses, camera2world(sample, "opencv")))
    path = folder / NPZ
    if not path.is_file():
        return None
    arrays = load_npz(path)
    native2world = _native2world(sample, config.frame, config.up_axis)
    if "object2world" in arrays:
        poses = checked_poses(path, "object2world", arrays["object2world"], sample, config.unit_scale)
        return rigid_object_motion(sample, canonical_motion(poses, native2world))
    if "part2world" not in arrays:
        raise ValidationError(f"{path}: needs field 'object2world' (T, 4, 4) or 'part2world' (K, T, 4, 4)")
    parts = check_array(str(path), "part2world", arrays["part2world"], (None, None, 4, 4), "f")
    if "point_labels" not in arrays:
        raise ValidationError(f"{path}: field 'point_labels' (P,) is needed with 'part2world'")
    n_points = len(sample.canonical_object.points)
    labels = check_array(str(path), "point_labels", arrays["point_labels"], ("P",), "iu", {"P": n_points})
    if labels.size and (labels.min() < 0 or labels.max() >= len(parts)):
        raise ValidationError(f"{path}: field 'point_labels' outside [0, K={len(parts)})")
    scale = config.unit_scale
    transforms = np.stack([
        canonical_motion(checked_poses(path, f"part2world[{k}]", poses, sample, scale), native2world)
        for k, poses in enumerate(parts)
    ])  # fmt: skip
    return ObjectMotion(transforms, labels.astype(np.int64), (None,) * len(parts))


def read_object_pose(folder: Path, sample: Sample, config: ObjectPoseConfig) -> HOIResult:
    """Convert one sample folder of object poses (module docstring)."""
    motion = read_object_motion(folder, sample, config)
    if motion is None:
        raise UserError(f"{folder}: neither {NPZ} nor {FOUNDATIONPOSE_DIR}/*.txt (the object poses)")
    return make_result(sample, NAME, motion)


ADAPTER = BaselineAdapter(NAME, VERSION, read_object_pose, f"{NPZ} or {FOUNDATIONPOSE_DIR}/*.txt")
SPEC = adapter_spec(
    ADAPTER,
    "Generic per-frame object poses (object_pose.npz, or FoundationPose ob_in_cam/*.txt), imported",
    ObjectPoseConfig,
    capabilities=(),
    reference="generic layout (docs/baselines.md); e.g. SAM3D + FoundationPose (Wen et al., CVPR 2024)",
)
