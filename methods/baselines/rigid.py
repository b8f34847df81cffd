"""``rigid`` baseline: the whole object as one rigid body, as zero-shot rigid-object methods treat it.

Every canonical Gaussian is "dynamic" and follows one SE(3) per frame, fitted by ArtHOI's Stage I with
the same losses except the binding loss L_a (with a single part there are no static Gaussians to bind
to): L_r^o + λ_s L_s + λ_tr L_tr. The pieces are the ``arthoi`` method's
(:mod:`arthoi_bench.methods.arthoi.method`); only the part segmentation is left out. Output: K = 1 part
holding every canonical point, and a joint fitted to its transforms (None when the fit fails).

Only numpy and the toolkit's light modules are imported at module level.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from arthoi_bench.api.method import Ablation, MethodSpec, RunContext
from arthoi_bench.api.result import HOIResult, ObjectMotion
from arthoi_bench.api.sample import Sample
from arthoi_bench.methods.arthoi.method import (
    StageOptions,
    build_cloud,
    fit_part_joint,
    run_stage1_logged,
    track_object,
    write_outputs,
)


@dataclass(frozen=True)
class RigidConfig(StageOptions):
    """Options of the ``rigid`` baseline (those of ``arthoi`` without the binding loss)."""


def run(sample: Sample, config: RigidConfig, ctx: RunContext) -> HOIResult:
    """Fit one rigid transform per frame to the whole object with Stage I.

    Args:
        sample: the sample's inputs (video, object masks, camera, canonical object).
        config: options.
        ctx: run context (``rng``, ``log``, ``track``).

    Returns:
        An :class:`HOIResult` with K = 1: ``part_transforms`` (1, T, 4, 4), every point label 0, and the
        joint fitted to the transforms. Diagnostics: ``stage1_loss_curves``, ``appearance_loss``, track
        counts; ``timings`` per stage.
    """
    from arthoi_bench.methods.arthoi.flow_segmentation import render_canonical

    start = time.perf_counter()
    timings: dict[str, float] = {}

    tic = time.perf_counter()
    render = render_canonical(sample, supersample=1)
    cloud, appearance_loss = build_cloud(sample, config, ctx, render)
    timings["gaussians"] = time.perf_counter() - tic

    tic = time.perf_counter()
    binding = track_object(sample, cloud, render.point_visible, config)
    timings["tracking"] = time.perf_counter() - tic

    tic = time.perf_counter()
    is_dynamic = np.ones(len(cloud), dtype=bool)
    (stage1,) = run_stage1_logged(sample, cloud, is_dynamic, binding, None, config, ctx, "rigid stage I")
    timings["stage1"] = time.perf_counter() - tic

    transforms = stage1.part_transforms[None]
    points = sample.canonical_object.points
    joint = fit_part_joint(stage1.part_transforms, points, config)
    tic = time.perf_counter()
    outputs = write_outputs(
        sample, cloud, is_dynamic, np.zeros(len(cloud), dtype=np.int64), transforms, [stage1], config, ctx
    )
    if outputs:
        timings["outputs"] = time.perf_counter() - tic
    kind = joint.joint_type if joint is not None else "none"
    ctx.log(
        f"rigid: sample '{sample.id}': {len(cloud)} Gaussians, {binding.n_bound}/{binding.n_tracked} bound "
        f"tracks, joint {kind}, stage I {timings['stage1']:.1f} s"
    )
    timings["total"] = time.perf_counter() - start
    diagnostics: dict[str, Any] = {
        "appearance_loss": appearance_loss,
        "stage1_loss_curves": stage1.loss_curves,
        "stage1_iterations": np.asarray(stage1.timings["iterations"]),
        "n_gaussians": len(cloud),
        "n_tracks": binding.n_tracked,
        "n_bound_tracks": binding.n_bound,
    }
    if outputs:
        diagnostics["outputs"] = outputs
    return HOIResult(
        sample_id=sample.id, method=SPEC.name, ablation="default", n_frames=sample.n_frames,
        fps=sample.fps,
        object_motion=ObjectMotion(
            part_transforms=transforms, point_labels=np.zeros(len(points), dtype=np.int64), joints=(joint,)
        ),
        timings=timings, diagnostics=diagnostics,
    )  # fmt: skip


SPEC = MethodSpec(
    name="rigid",
    description=(
        "Whole object as one rigid body (as zero-shot rigid-object methods do): ArtHOI Stage I on all "
        "Gaussians, without L_a"
    ),
    config_cls=RigidConfig,
    run=run,
    ablations={"default": Ablation("one rigid part, Stage I with L_r^o + L_s + L_tr")},
    capabilities=frozenset({"RGB", "ZS"}),
    kind="baseline",
    reference="ArtHOI (paper/arthoi-paper.tex), rigid-object baselines",
)
