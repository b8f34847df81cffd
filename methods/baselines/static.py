"""``static`` baseline: nothing moves — one part at its frame-0 pose in every frame."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from arthoi_bench.api.method import Ablation, MethodSpec, RunContext
from arthoi_bench.api.result import HOIResult, ObjectMotion
from arthoi_bench.api.sample import Sample


@dataclass(frozen=True)
class StaticConfig:
    """The static baseline has no options."""


def run(sample: Sample, config: StaticConfig, ctx: RunContext) -> HOIResult:
    """Return identity transforms for a single part holding every canonical point.

    Args:
        sample: the input sample (only its frame count, fps and canonical point count are read).
        config: unused.
        ctx: run context (only logged to).

    Returns:
        An :class:`HOIResult` with K = 1: ``part_transforms`` (1, T, 4, 4) identities, all point labels 0
        and no joint estimate.
    """
    start = time.perf_counter()
    n_frames = sample.n_frames
    transforms = np.broadcast_to(np.eye(4), (1, n_frames, 4, 4)).copy()
    labels = np.zeros(len(sample.canonical_object.points), dtype=np.int64)
    ctx.log(f"static: {n_frames} identity transforms for sample '{sample.id}'")
    return HOIResult(
        sample_id=sample.id,
        method=SPEC.name,
        ablation="default",
        n_frames=n_frames,
        fps=sample.fps,
        object_motion=ObjectMotion(part_transforms=transforms, point_labels=labels, joints=(None,)),
        timings={"total": time.perf_counter() - start},
    )


SPEC = MethodSpec(
    name="static",
    description=(
        "No articulation: every part stays at its frame-0 pose (identity transforms) — "
        "the floor any method must beat"
    ),
    config_cls=StaticConfig,
    run=run,
    ablations={"default": Ablation("identity transforms")},
    capabilities=frozenset(),
    kind="baseline",
)
