"""LINGO adapter: one SMPL-X pickle per sequence, y-up, 30 fps (docs/baselines.md).

Native layout of one sample folder: a single ``*.pkl`` holding a dict with ``transl`` (T, 3) metres,
``global_orient`` (T, 3) and ``body_pose`` (T, 63) axis-angle radians, ``scene_name`` and ``raw_text``.
LINGO drives the SMPL-X **male** model with zero betas and relaxed (mean) hands, in a y-up world.

Conversion: read with the restricted unpickler; the root parameters are moved to the z-up world once
(:meth:`~arthoi_bench.body.smplx_model.SMPLXBody.params_from_y_up`, about the rest pelvis), the result's
human is ``smplx-male``. LINGO synthesises no object motion (``object_motion`` is None). The text and
scene name are kept in the diagnostics.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from arthoi_bench.api.result import HOIResult
from arthoi_bench.api.sample import Sample
from arthoi_bench.fileio import load_pickle_restricted
from arthoi_bench.methods.baselines.adapters.base import (
    BaselineAdapter,
    adapter_spec,
    check_fps,
    find_file,
    make_result,
    smplx_human,
)

NAME = "lingo"
VERSION = "1"


@dataclass(frozen=True)
class LingoConfig:
    """Options of the LINGO import."""

    fps: float = field(default=30.0, metadata={"help": "frame rate of the LINGO output (30 fps)"})
    gender: Literal["neutral", "male", "female"] = field(
        default="male", metadata={"help": "SMPL-X model LINGO drove (its release uses the male model)"}
    )


def read_lingo(folder: Path, sample: Sample, config: LingoConfig) -> HOIResult:
    """Convert one LINGO sample folder (module docstring)."""
    check_fps(config.fps, sample, str(folder))
    path = find_file(folder, "*.pkl", "LINGO pickle")
    doc = load_pickle_restricted(path)
    human = smplx_human(path, doc, sample, config.gender, up_axis="y", betas=None)
    info = {key: str(doc[key]) for key in ("scene_name", "raw_text") if key in doc}
    return make_result(sample, NAME, None, human, info)


ADAPTER = BaselineAdapter(NAME, VERSION, read_lingo, "one SMPL-X *.pkl, y-up")
SPEC = adapter_spec(
    ADAPTER,
    "LINGO outputs (SMPL-X male pickle, y-up, 30 fps), imported",
    LingoConfig,
    capabilities=("HOI", "Phy"),
    reference="Jiang et al., Autonomous Character-Scene Interaction Synthesis from Text Instruction (LINGO), "
    "SIGGRAPH Asia 2024",
)
