"""ZeroHSI-style results: SMPL-X human + rigid object poses (docs/baselines.md).

ZeroHSI distils video-model outputs into a 4D human (SMPL-X) and a rigidly moving object. Its files are
not public, so a ZeroHSI sample folder uses the generic layouts: ``smplx.npz``
(:mod:`~arthoi_bench.methods.baselines.adapters.smplx_params`) and ``object_pose.npz`` with
``object2world`` (:mod:`~arthoi_bench.methods.baselines.adapters.object_pose`), both required, in a world
whose up axis is ``up_axis`` (default y, as SMPL-X).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from arthoi_bench.api.errors import UserError
from arthoi_bench.api.result import HOIResult
from arthoi_bench.api.sample import Sample
from arthoi_bench.methods.baselines.adapters.base import BaselineAdapter, adapter_spec, check_fps, make_result
from arthoi_bench.methods.baselines.adapters.object_pose import ObjectPoseConfig, read_object_motion
from arthoi_bench.methods.baselines.adapters.smplx_params import read_smplx_motion

NAME = "zerohsi"
VERSION = "1"


@dataclass(frozen=True)
class ZeroHSIConfig:
    """Options of the ZeroHSI import."""

    up_axis: Literal["y", "z"] = field(
        default="y", metadata={"help": "up axis of the human and object world"}
    )
    gender: Literal["neutral", "male", "female"] = field(default="neutral", metadata={"help": "SMPL-X model"})
    fps: float = field(default=0.0, metadata={"help": "frame rate of the output; 0 = the video's"})


def read_zerohsi(folder: Path, sample: Sample, config: ZeroHSIConfig) -> HOIResult:
    """Convert one ZeroHSI-style sample folder (module docstring)."""
    if config.fps:
        check_fps(config.fps, sample, str(folder))
    human = read_smplx_motion(folder, sample, config.up_axis, config.gender)
    motion = read_object_motion(folder, sample, ObjectPoseConfig(frame="world", up_axis=config.up_axis))
    if motion is None:
        raise UserError(f"{folder}: object_pose.npz (the object poses) is missing")
    return make_result(sample, NAME, motion, human)


ADAPTER = BaselineAdapter(NAME, VERSION, read_zerohsi, "smplx.npz + object_pose.npz")
SPEC = adapter_spec(
    ADAPTER,
    "ZeroHSI-style outputs (SMPL-X smplx.npz + rigid object_pose.npz), imported",
    ZeroHSIConfig,
    capabilities=("HOI", "ZS"),
    reference="Li et al., ZeroHSI: Zero-Shot 4D Human-Scene Interaction by Video Generation, 2024",
)
