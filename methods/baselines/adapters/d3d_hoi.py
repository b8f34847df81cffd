"""D3D-HOI adapter: ``params.npy`` (object pose, size, per-frame part motion) + the CAD model's joint.

Native layout of one sample folder (docs/baselines.md):

- ``params.npy``: what D3D-HOI's ``save_parameters`` writes, an ``np.save``-d dict with ``obj_rot_angle``
  (6,) the object rotation in PyTorch3D's 6D form (``rotation_6d_to_matrix``: the first two rows,
  Gram–Schmidt), ``obj_offset`` (3,) the object position (× ``scale`` = cm), ``obj_dim`` (3,) its size in
  cm, ``part_motion`` (T,) the moving part's state per frame (radians, or × ``scale`` = cm for a
  prismatic part); all in D3D-HOI's camera frame (PyTorch3D axes: x left, y up, z forward);
- ``joint.json``: the moved part's joint of the CAD model D3D-HOI fitted, in the object's (scaled CAD)
  frame: ``{"type": "revolute" | "prismatic", "axis": [3], "origin": [3] (cm)}``;
- optional ``part_labels.npy``: (P,) 0/1 labels of the sample's canonical points (1 = the moved part).

Conversion: a camera point is ``x_cam = R x_obj + offset`` (column vectors, R from the 6D rows), cm → m,
PyTorch3D → OpenCV axes, then the sample's cam2world. The object stands still (D3D-HOI fits one pose per
video): part 0 (base) is the identity, part 1 turns about (or slides along) the world axis by
``part_motion[t] − part_motion[0]``. D3D-HOI is given the CAD model *with its part segmentation*, so
without ``part_labels.npy`` the moved part's canonical points are those of GT part ``gt_part`` (the spec
declares ``part_labels``; tables mark it).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from arthoi_bench.api.errors import ValidationError
from arthoi_bench.api.result import HOIResult
from arthoi_bench.api.sample import Sample
from arthoi_bench.fileio import load_npy_restricted
from arthoi_bench.geometry.rotations import apply_transform
from arthoi_bench.methods.baselines.adapters.base import (
    BaselineAdapter,
    NativeJoint,
    adapter_spec,
    articulated_motion,
    camera2world,
    check_frames,
    field_array,
    make_result,
    moving_part_labels,
    unit_rows,
)

NAME = "d3d-hoi"
VERSION = "1"
CM = 0.01


@dataclass(frozen=True)
class D3DHOIConfig:
    """Options of the D3D-HOI import."""

    scale: float = field(
        default=1.0, metadata={"help": "D3D-HOI's --scale: obj_offset and prismatic part_motion × scale = cm"}
    )
    gt_part: int = field(
        default=1, metadata={"help": "GT part whose canonical points move (without part_labels.npy)"}
    )


def rotation_6d_to_matrix(d6: np.ndarray) -> np.ndarray:
    """PyTorch3D's 6D rotation (two rows, Gram–Schmidt) → (3, 3), rows ``b1, b2, b1 × b2``.

    Raises:
        ValueError: degenerate (parallel or zero) rows.
    """
    a1, a2 = np.asarray(d6, dtype=np.float64).reshape(2, 3)
    if np.linalg.norm(a1) < 1e-12:
        raise ValueError("first 6D row is zero")
    b1 = a1 / np.linalg.norm(a1)
    b2 = a2 - (b1 @ a2) * b1
    if np.linalg.norm(b2) < 1e-12:
        raise ValueError("6D rows are parallel")
    b2 = b2 / np.linalg.norm(b2)
    return np.stack([b1, b2, np.cross(b1, b2)])


def read_joint_json(path: Path) -> tuple[str, np.ndarray, np.ndarray]:
    """``(type, axis (3,), origin (3,) cm)`` of ``joint.json``; errors name the file and field."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValidationError(f"{path}: file is missing (the CAD joint D3D-HOI moved)") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValidationError(f"{path}: not valid JSON ({exc})") from None
    kinds = {
        "revolute": "revolute",
        "rotation": "revolute",
        "prismatic": "prismatic",
        "translation": "prismatic",
    }
    joint_type = kinds.get(str(doc.get("type", "")).lower()) if isinstance(doc, dict) else None
    if joint_type is None:
        raise ValidationError(f"{path}: field 'type' must be one of {sorted(kinds)}")
    axis, origin = (field_array(doc, path, key) for key in ("axis", "origin"))
    for key, value in (("axis", axis), ("origin", origin)):
        if value.shape != (3,) or not np.isfinite(value).all():
            raise ValidationError(f"{path}: field '{key}' must be 3 finite numbers")
    return joint_type, unit_rows(path, "axis", axis[None])[0], origin


def read_d3d_hoi(folder: Path, sample: Sample, config: D3DHOIConfig) -> HOIResult:
    """Convert one D3D-HOI sample folder (module docstring)."""
    params_path = folder / "params.npy"
    doc = load_npy_restricted(params_path)
    rot6d, offset, dims = (
        field_array(doc, params_path, k) for k in ("obj_rot_angle", "obj_offset", "obj_dim")
    )
    motion = field_array(doc, params_path, "part_motion").reshape(-1)
    check_frames(params_path, "part_motion", len(motion), sample)
    if rot6d.size != 6 or offset.size != 3 or dims.size != 3:
        raise ValidationError(f"{params_path}: obj_rot_angle needs 6 values, obj_offset and obj_dim 3")
    try:
        obj2cam_rot = rotation_6d_to_matrix(rot6d)
    except ValueError as exc:
        raise ValidationError(f"{params_path}: field 'obj_rot_angle' is not a rotation ({exc})") from None
    joint_type, axis_obj, origin_obj = read_joint_json(folder / "joint.json")
    cam2world = camera2world(sample, "pytorch3d")
    pivot_cam = (obj2cam_rot @ origin_obj + offset.reshape(3) * config.scale) * CM
    axis_world = cam2world[:3, :3] @ obj2cam_rot @ axis_obj
    pivot_world = apply_transform(cam2world, pivot_cam[None])[0]
    states = motion if joint_type == "revolute" else motion * config.scale * CM
    n_frames = sample.n_frames
    joint = NativeJoint(joint_type, np.tile(axis_world, (n_frames, 1)), np.tile(pivot_world, (n_frames, 1)),
                        states)  # fmt: skip
    labels, labels_source = moving_part_labels(folder, sample, config.gt_part)
    return make_result(
        sample, NAME, articulated_motion(labels, joint), None,
        {"labels_source": labels_source, "obj_dim_m": (dims.reshape(3) * CM).tolist()},
    )  # fmt: skip


ADAPTER = BaselineAdapter(NAME, VERSION, read_d3d_hoi, "params.npy + joint.json (camera frame)")
SPEC = adapter_spec(
    ADAPTER,
    "D3D-HOI outputs (params.npy object pose + per-frame part motion, camera frame), imported",
    D3DHOIConfig,
    capabilities=("HOI", "Art"),
    reference="Xu et al., D3D-HOI: Dynamic 3D Human-Object Interactions from Videos, 2021",
    uses_ground_truth=("part_labels",),
)
