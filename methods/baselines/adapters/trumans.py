"""TRUMANS adapter: an SMPL-X pickle and the object's 4 × 4 poses, y-up (docs/baselines.md).

Native layout of one sample folder:

- one ``*.pkl``: a dict with ``global_orient`` (T, 3), ``body_pose`` (T, 63), ``left_hand_pose`` /
  ``right_hand_pose`` (T, 45) axis-angle radians, ``transl`` (T, 3) metres, optionally ``betas``;
- ``object_mat.npy``: (T, 4, 4) object → world poses (metres), y-up.

Conversion: the SMPL-X root parameters are moved to the z-up world once (about the rest pelvis); the
object becomes one rigid part, ``canonical2world[t] = C M_t M_0⁻¹ C⁻¹`` with ``C`` the y-up → z-up
rotation (:func:`~arthoi_bench.methods.baselines.adapters.base.canonical_motion`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from arthoi_bench.api.result import HOIResult
from arthoi_bench.api.sample import Sample
from arthoi_bench.fileio import load_npy_restricted, load_pickle_restricted
from arthoi_bench.methods.baselines.adapters.base import (
    Y_UP_TO_Z_UP_4X4,
    BaselineAdapter,
    adapter_spec,
    canonical_motion,
    check_fps,
    checked_poses,
    find_file,
    make_result,
    rigid_object_motion,
    smplx_human,
)

NAME = "trumans"
VERSION = "1"


@dataclass(frozen=True)
class TrumansConfig:
    """Options of the TRUMANS import."""

    fps: float = field(default=30.0, metadata={"help": "frame rate of the TRUMANS output"})
    gender: Literal["neutral", "male", "female"] = field(
        default="neutral", metadata={"help": "SMPL-X model the parameters are for"}
    )


def read_trumans(folder: Path, sample: Sample, config: TrumansConfig) -> HOIResult:
    """Convert one TRUMANS sample folder (module docstring)."""
    check_fps(config.fps, sample, str(folder))
    path = find_file(folder, "*.pkl", "TRUMANS SMPL-X pickle")
    human = smplx_human(path, load_pickle_restricted(path), sample, config.gender, up_axis="y")
    mat_path = folder / "object_mat.npy"
    poses = checked_poses(mat_path, "object_mat", load_npy_restricted(mat_path), sample)
    transforms = canonical_motion(poses, Y_UP_TO_Z_UP_4X4)
    return make_result(sample, NAME, rigid_object_motion(sample, transforms), human)


ADAPTER = BaselineAdapter(NAME, VERSION, read_trumans, "SMPL-X *.pkl + object_mat.npy, y-up")
SPEC = adapter_spec(
    ADAPTER,
    "TRUMANS outputs (SMPL-X pickle + 4x4 object poses, y-up), imported",
    TrumansConfig,
    capabilities=("HOI", "Phy"),
    reference="Jiang et al., Scaling Up Dynamic Human-Scene Interaction Modeling (TRUMANS), CVPR 2024",
)
