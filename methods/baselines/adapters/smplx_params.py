"""Generic SMPL-X parameters per frame (docs/baselines.md).

Native layout of one sample folder: ``smplx.npz`` with ``transl`` (T, 3) metres, ``global_orient`` (T, 3)
and ``body_pose`` (T, 63) axis-angle radians, optionally ``left_hand_pose`` / ``right_hand_pose``
(T, 45), ``jaw_pose`` / ``leye_pose`` / ``reye_pose`` (T, 3), ``expression`` (T, E) and ``betas`` (S,) or
(T, S) (averaged). Options: ``up_axis`` (``y``, SMPL-X's own, converted once about the rest pelvis, or
``z``), ``gender`` (the SMPL-X model). The folder may also hold the object poses of
:mod:`~arthoi_bench.methods.baselines.adapters.object_pose` (``object_pose.npz`` or ``ob_in_cam/``),
read with that layout's default options.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from arthoi_bench.api.result import HOIResult, HumanMotion
from arthoi_bench.api.sample import Sample
from arthoi_bench.fileio import load_npz
from arthoi_bench.methods.baselines.adapters.base import (
    BaselineAdapter,
    adapter_spec,
    check_fps,
    make_result,
    smplx_human,
)
from arthoi_bench.methods.baselines.adapters.object_pose import ObjectPoseConfig, read_object_motion

NAME = "smplx-params"
VERSION = "1"
NPZ = "smplx.npz"


@dataclass(frozen=True)
class SMPLXParamsConfig:
    """Options of the generic SMPL-X import."""

    up_axis: Literal["y", "z"] = field(default="y", metadata={"help": "up axis of the parameters' world"})
    gender: Literal["neutral", "male", "female"] = field(
        default="neutral", metadata={"help": "SMPL-X model the parameters are for"}
    )
    fps: float = field(default=0.0, metadata={"help": "frame rate of the parameters; 0 = the video's"})


def read_smplx_motion(folder: Path, sample: Sample, up_axis: str, gender: str) -> HumanMotion:
    """The human of ``folder/smplx.npz`` (module docstring), for the ``smplx[-gender]`` body model."""
    path = folder / NPZ
    return smplx_human(path, load_npz(path), sample, gender, up_axis)


def read_smplx_params(folder: Path, sample: Sample, config: SMPLXParamsConfig) -> HOIResult:
    """Convert one sample folder of SMPL-X parameters, with the object poses when present."""
    if config.fps:
        check_fps(config.fps, sample, str(folder))
    human = read_smplx_motion(folder, sample, config.up_axis, config.gender)
    return make_result(sample, NAME, read_object_motion(folder, sample, ObjectPoseConfig()), human)


ADAPTER = BaselineAdapter(NAME, VERSION, read_smplx_params, f"{NPZ} (+ optional object poses)")
SPEC = adapter_spec(
    ADAPTER,
    "Generic per-frame SMPL-X parameters (smplx.npz, y-up by default), imported",
    SMPLXParamsConfig,
    capabilities=(),
    reference="generic layout (docs/baselines.md)",
)
