"""3DADN adapter: per-frame articulation estimates of one part in the camera frame (docs/baselines.md).

3DADN (Qian et al., "Understanding 3D Object Articulation in Internet Videos") predicts, per frame, the
articulated plane, its rotation (or translation) axis and the angle; its own files are detectron2
prediction dumps, so this adapter reads the per-frame estimates exported into one file:

- ``articulation.npz``: ``joint_type`` (str, ``"revolute"`` or ``"prismatic"``), ``axis`` (T, 3) or (3,)
  the axis direction, ``pivot`` (T, 3) or (3,) a point on it (metres), and ``angle`` (T,) radians
  (revolute) or ``translation`` (T,) metres (prismatic), the part's state relative to its closed pose —
  all in the camera frame (OpenCV axes by default: ``-o camera_axes=pytorch3d`` for x left, y up);
- optional ``part_labels.npy``: (P,) 0/1 labels of the sample's canonical points (1 = the moving part).

Conversion: axes and pivots to the world with the sample's cam2world; part 1's transform at frame t is
``J_t J_0⁻¹`` (``J_t`` the joint at its frame-t axis and state), so per-frame axis estimates are kept;
part 0 (base) is the identity. The joint estimate is frame 0's axis and pivot with the states relative
to frame 0. Without ``part_labels.npy`` the moving points are those of GT part ``gt_part`` (the spec
declares ``part_labels``; tables mark it).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from arthoi_bench.api.errors import ValidationError
from arthoi_bench.api.result import HOIResult
from arthoi_bench.api.sample import Sample
from arthoi_bench.api.validation import check_array
from arthoi_bench.fileio import load_npz
from arthoi_bench.geometry.rotations import apply_transform
from arthoi_bench.methods.baselines.adapters.base import (
    BaselineAdapter,
    NativeJoint,
    adapter_spec,
    articulated_motion,
    camera2world,
    check_frames,
    make_result,
    moving_part_labels,
    unit_rows,
)

NAME = "3dadn"
VERSION = "1"


@dataclass(frozen=True)
class DADNConfig:
    """Options of the 3DADN import."""

    camera_axes: Literal["opencv", "pytorch3d"] = field(
        default="opencv", metadata={"help": "axes of the camera frame of articulation.npz"}
    )
    gt_part: int = field(
        default=1, metadata={"help": "GT part whose canonical points move (without part_labels.npy)"}
    )


def _per_frame(path: Path, name: str, value: np.ndarray, sample: Sample) -> np.ndarray:
    """(T, 3) per-frame vectors from (T, 3) or one (3,) shared by every frame, frame count checked."""
    array = np.asarray(value, dtype=np.float64)
    if array.shape == (3,):
        array = np.tile(array, (sample.n_frames, 1))
    array = check_array(str(path), name, array, (None, 3), "f")
    check_frames(path, name, len(array), sample)
    return array


def read_3dadn(folder: Path, sample: Sample, config: DADNConfig) -> HOIResult:
    """Convert one 3DADN sample folder (module docstring)."""
    path = folder / "articulation.npz"
    arrays = load_npz(path)
    joint_type = str(arrays.get("joint_type", "")).lower()
    state_key = {"revolute": "angle", "prismatic": "translation"}.get(joint_type)
    if state_key is None:
        raise ValidationError(f"{path}: field 'joint_type' must be 'revolute' or 'prismatic'")
    for key in ("axis", "pivot", state_key):
        if key not in arrays:
            raise ValidationError(f"{path}: field '{key}' is missing (found {sorted(arrays)})")
    states = check_array(str(path), state_key, np.asarray(arrays[state_key], np.float64), (None,), "f")
    check_frames(path, state_key, len(states), sample)
    axis_cam = unit_rows(path, "axis", _per_frame(path, "axis", arrays["axis"], sample))
    pivot_cam = _per_frame(path, "pivot", arrays["pivot"], sample)
    cam2world = camera2world(sample, config.camera_axes)
    joint = NativeJoint(
        joint_type, axis_cam @ cam2world[:3, :3].T, apply_transform(cam2world, pivot_cam), states
    )
    labels, labels_source = moving_part_labels(folder, sample, config.gt_part)
    return make_result(
        sample, NAME, articulated_motion(labels, joint), None, {"labels_source": labels_source}
    )


ADAPTER = BaselineAdapter(
    NAME, VERSION, read_3dadn, "articulation.npz (per-frame axis + angle, camera frame)"
)
SPEC = adapter_spec(
    ADAPTER,
    "3DADN per-frame part articulation estimates (axis, pivot, angle; camera frame), imported",
    DADNConfig,
    capabilities=("Art",),
    reference="Qian et al., Understanding 3D Object Articulation in Internet Videos (3DADN), CVPR 2022",
    uses_ground_truth=("part_labels",),
)
