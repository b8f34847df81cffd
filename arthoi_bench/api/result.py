"""The HOIResult contract: what a method returns, saved as a versioned ``.npz`` + ``.json`` pair.

Object motion is expressed on the Sample's canonical object: ``point_labels`` assigns each canonical
surface point to one of K estimated parts (0 = the part the method treats as the base), and
``part_transforms[k, t]`` maps canonical (frame-0) world points of part k to world points at frame t.
Human motion is body-model parameters; the toolkit computes vertices and joints itself so that every
method is measured through the same body model.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from arthoi_bench.api.errors import ValidationError
from arthoi_bench.api.sample import JOINT_TYPES
from arthoi_bench.api.validation import check_array, check_rigid
from arthoi_bench.fileio import atomic_save_npz, atomic_write_json, load_npz, read_json

SCHEMA = "arthoi-bench/hoi-result"
SCHEMA_VERSION = 1


@dataclass(frozen=True)
class JointEstimate:
    """A method's estimate of one part's joint.

    Attributes:
        joint_type: ``"fixed"``, ``"revolute"`` or ``"prismatic"``.
        axis: (3,) unit direction, world.
        pivot: (3,) a point on the axis, world (meaningful for revolute joints).
        states: (T,) opening relative to frame 0, radians or metres.
    """

    joint_type: str
    axis: np.ndarray
    pivot: np.ndarray
    states: np.ndarray


@dataclass(frozen=True)
class ObjectMotion:
    """Per-part rigid motion of the canonical object.

    Attributes:
        part_transforms: (K, T, 4, 4) canonical (frame 0) → world at frame t.
        point_labels: (P,) int in [0, K): the part of each canonical surface point.
        joints: K entries, a :class:`JointEstimate` or None (no estimate, e.g. the base).
    """

    part_transforms: np.ndarray
    point_labels: np.ndarray
    joints: tuple[JointEstimate | None, ...] = ()


@dataclass(frozen=True)
class HumanMotion:
    """Body-model parameters.

    Attributes:
        body_model: registered body-model name (``arthoi_bench.body``), e.g. ``"mesh"``, ``"anny"``.
        params: per-frame parameters, each (T, ...) float.
        constants: per-sequence arrays (shape betas, a mesh's faces, …), any shape.
    """

    body_model: str
    params: Mapping[str, np.ndarray]
    constants: Mapping[str, np.ndarray] = field(default_factory=dict)


@dataclass(frozen=True)
class HOIResult:
    """A method's output for one sample.

    Attributes:
        sample_id: the sample it answers.
        method: method name; ablation: ablation name.
        n_frames: T; fps: frames per second of the motion.
        object_motion: articulated object motion, or None.
        human_motion: human motion, or None.
        render: optional (T, H, W, 3) uint8 video of the reconstruction.
        timings: seconds per stage.
        diagnostics: arrays (saved in the npz) and JSON-able values (saved in the json) for inspection.
    """

    sample_id: str
    method: str
    ablation: str
    n_frames: int
    fps: float
    object_motion: ObjectMotion | None = None
    human_motion: HumanMotion | None = None
    render: np.ndarray | None = None
    timings: Mapping[str, float] = field(default_factory=dict)
    diagnostics: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, where: str | None = None, n_points: int | None = None) -> None:
        """Check shapes, dtypes, finiteness and frame counts; raise :class:`ValidationError`.

        Args:
            where: context for messages (defaults to the sample id).
            n_points: when given, the canonical point count P that ``point_labels`` must match.
        """
        where = where or f"result for sample '{self.sample_id}'"
        sizes: dict[str, int] = {"T": int(self.n_frames)}
        if n_points is not None:
            sizes["P"] = n_points
        if self.n_frames < 1:
            raise ValidationError(f"{where}: field 'n_frames' must be ≥ 1, got {self.n_frames}")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise ValidationError(f"{where}: field 'fps' must be positive, got {self.fps}")
        motion = self.object_motion
        if motion is not None:
            check_array(
                where, "object_motion.part_transforms", motion.part_transforms, ("K", "T", 4, 4), "f", sizes
            )
            check_rigid(where, "object_motion.part_transforms", motion.part_transforms)
            labels = check_array(
                where, "object_motion.point_labels", motion.point_labels, ("P",), "iu", sizes
            )
            if len(labels) and (labels.min() < 0 or labels.max() >= sizes["K"]):
                raise ValidationError(
                    f"{where}: field 'object_motion.point_labels' outside [0, K={sizes['K']})"
                )
            if motion.joints and len(motion.joints) != sizes["K"]:
                raise ValidationError(
                    f"{where}: field 'object_motion.joints' has {len(motion.joints)} entries, K={sizes['K']}"
                )
            for k, joint in enumerate(motion.joints):
                if joint is None:
                    continue
                if joint.joint_type not in JOINT_TYPES:
                    raise ValidationError(f"{where}: joint {k} has unknown type '{joint.joint_type}'")
                check_array(where, f"object_motion.joints[{k}].axis", joint.axis, (3,), "f")
                check_array(where, f"object_motion.joints[{k}].pivot", joint.pivot, (3,), "f")
                check_array(where, f"object_motion.joints[{k}].states", joint.states, ("T",), "f", sizes)
        if self.human_motion is not None:
            for name, value in self.human_motion.params.items():
                shape = ("T",) + (None,) * (np.ndim(value) - 1)
                check_array(where, f"human_motion.params.{name}", value, shape, "f", sizes)
            for name, value in self.human_motion.constants.items():
                check_array(where, f"human_motion.constants.{name}", value, (None,) * np.ndim(value), "fiub")
        if self.render is not None:
            check_array(where, "render", self.render, ("T", None, None, 3), "u", sizes)

    # ------------------------------------------------------------------ files
    def save(self, stem: Path) -> None:
        """Write ``stem.npz`` then ``stem.json`` atomically; the json is written last and marks completion."""
        stem = Path(stem)
        arrays: dict[str, np.ndarray] = {}
        meta: dict[str, Any] = {
            "schema": SCHEMA,
            "schema_version": SCHEMA_VERSION,
            "sample_id": self.sample_id,
            "method": self.method,
            "ablation": self.ablation,
            "n_frames": int(self.n_frames),
            "fps": float(self.fps),
            "timings": {k: float(v) for k, v in self.timings.items()},
            "object_motion": None,
            "human_motion": None,
            "diagnostics": {},
        }
        if self.object_motion is not None:
            arrays["object_motion.part_transforms"] = self.object_motion.part_transforms
            arrays["object_motion.point_labels"] = self.object_motion.point_labels
            joints_meta = []
            for k, joint in enumerate(self.object_motion.joints):
                if joint is None:
                    joints_meta.append(None)
                    continue
                joints_meta.append(
                    {"type": joint.joint_type, "axis": joint.axis.tolist(), "pivot": joint.pivot.tolist()}
                )
                arrays[f"object_motion.joints.{k}.states"] = joint.states
            meta["object_motion"] = {"joints": joints_meta}
        if self.human_motion is not None:
            meta["human_motion"] = {
                "body_model": self.human_motion.body_model,
                "params": list(self.human_motion.params),
                "constants": list(self.human_motion.constants),
            }
            for name, value in self.human_motion.params.items():
                arrays[f"human_motion.{name}"] = value
            for name, value in self.human_motion.constants.items():
                arrays[f"human_motion.const.{name}"] = value
        if self.render is not None:
            arrays["render"] = self.render
        for key, value in self.diagnostics.items():
            if isinstance(value, np.ndarray):
                arrays[f"diagnostics.{key}"] = value
            else:
                meta["diagnostics"][key] = value
        meta["arrays"] = {key: {"shape": list(a.shape), "dtype": str(a.dtype)} for key, a in arrays.items()}
        atomic_save_npz(stem.with_suffix(".npz"), arrays)
        atomic_write_json(stem.with_suffix(".json"), meta)

    @classmethod
    def load(cls, stem: Path, n_points: int | None = None) -> HOIResult:
        """Read and validate a result pair; errors name the file and field."""
        stem = Path(stem)
        json_path, npz_path = stem.with_suffix(".json"), stem.with_suffix(".npz")
        meta = read_json(json_path)
        if not isinstance(meta, dict) or meta.get("schema") != SCHEMA:
            raise ValidationError(f"{json_path}: not an HOIResult file (field 'schema' != '{SCHEMA}')")
        if meta.get("schema_version") != SCHEMA_VERSION:
            raise ValidationError(
                f"{json_path}: field 'schema_version' is {meta.get('schema_version')}, "
                f"this toolkit reads {SCHEMA_VERSION}"
            )
        arrays = load_npz(npz_path)
        for key, info in meta.get("arrays", {}).items():
            if key not in arrays:
                raise ValidationError(f"{npz_path}: array '{key}' listed in {json_path.name} is missing")
            if list(arrays[key].shape) != info["shape"] or str(arrays[key].dtype) != info["dtype"]:
                raise ValidationError(
                    f"{npz_path}: array '{key}' has shape {arrays[key].shape}, json says {info['shape']}"
                )
        try:
            object_motion = None
            if meta["object_motion"] is not None:
                joints = tuple(
                    None
                    if j is None
                    else JointEstimate(
                        j["type"],
                        np.asarray(j["axis"], float),
                        np.asarray(j["pivot"], float),
                        arrays[f"object_motion.joints.{k}.states"],
                    )
                    for k, j in enumerate(meta["object_motion"]["joints"])
                )
                object_motion = ObjectMotion(
                    arrays["object_motion.part_transforms"], arrays["object_motion.point_labels"], joints
                )
            human_motion = None
            if meta["human_motion"] is not None:
                hm = meta["human_motion"]
                human_motion = HumanMotion(
                    hm["body_model"],
                    {n: arrays[f"human_motion.{n}"] for n in hm["params"]},
                    {n: arrays[f"human_motion.const.{n}"] for n in hm.get("constants", [])},
                )
            diagnostics: dict[str, Any] = dict(meta["diagnostics"])
            diagnostics.update(
                {k[len("diagnostics.") :]: v for k, v in arrays.items() if k.startswith("diagnostics.")}
            )
            result = cls(
                sample_id=meta["sample_id"],
                method=meta["method"],
                ablation=meta["ablation"],
                n_frames=meta["n_frames"],
                fps=meta["fps"],
                object_motion=object_motion,
                human_motion=human_motion,
                render=arrays.get("render"),
                timings=meta["timings"],
                diagnostics=diagnostics,
            )
        except KeyError as exc:
            raise ValidationError(f"{json_path}: missing field {exc}") from None
        except ValidationError as exc:
            raise ValidationError(f"{stem}: {exc}") from None
        if n_points is not None:
            result.validate(where=str(stem), n_points=n_points)
        return result
