"""Stage II variants on the same Stage I objects: contact, penetration and foot sliding per sample.

Stage I (segmentation, Gaussians, per-frame articulation) runs once per sample as ``arthoi-bench run -m
arthoi`` runs it (same per-sample seed) and is cached in ``--cache`` (pickles this script writes and
reads back; point it at a folder of your own); then each variant runs Stage II on it (seeded from the
run's generator, not its exact stream) and the toolkit's metrics score the result against the sample's
ground truth. Variants: ``prior`` (the pose prior unchanged), ``mesh`` (``collision_mesh``, the default),
``mesh-body`` (it on every vertex), ``unsigned`` (the paper's L_c), ``signed`` (``collision_signed``),
``signed-nofootprint``, ``body`` (the paper's L_c on the hands and ``collision_body`` on the rest of the
body), ``signed-body`` (both). Any ``-o key=value`` applies to Stage I and every variant (a cache holds
one Stage I: give each set of Stage I options its own ``--cache``).

    python benchmarks/stage2_variants.py --data-root DATA --dataset synth-hoi --cache /tmp/stage1-cache \\
        --variants prior,mesh,unsigned [--seed S] [-o contact_hold=false]

Prints one line per sample and variant, then the means over the samples (contact %, penetration %, foot
sliding cm), and writes ``<cache>/variants.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pickle
import time
from pathlib import Path

import numpy as np

VARIANTS = ("prior", "mesh", "mesh-body", "unsigned", "signed", "signed-nofootprint", "body", "signed-body")


def _stage1(sample, seed: int, config):  # noqa: ANN001, ANN202 - script helper
    """Segmentation + Stage I of ``arthoi`` under ``config`` (no Stage II); result and Stage II inputs."""
    import arthoi_bench.methods.arthoi.method as arthoi
    from arthoi_bench.runner import Context

    captured: dict = {}

    def capture(sample, cloud, part_of_gaussian, transforms, config, ctx, timings, diagnostics, point_labels):  # noqa: ANN001, ANN202
        captured.update(cloud=cloud, part=part_of_gaussian, transforms=transforms)

    original = arthoi._human_stage
    arthoi._human_stage = capture
    try:
        ctx = Context(seed=seed, show_progress=False)
        result = arthoi.run(sample.for_method(()), dataclasses.replace(config, write_outputs=False), ctx)
    finally:
        arthoi._human_stage = original
    return dict(captured, result=result, stage2_seed=int(ctx.rng.integers(2**31)))


def cached_stage1(cache: Path, sample, seed: int, config):  # noqa: ANN001, ANN201 - script helper
    """:func:`_stage1` of ``sample`` at the method seed ``seed`` (the runner's per-sample seed), cached.

    The cache is ``<cache>/<sample id>[.seed<seed>].stage1.pkl``, a pickle this script (or
    ``contact_targets.py``) wrote itself; it is read back only from the folder the user names.
    """
    from arthoi_bench.runner import sample_seed

    suffix = "" if seed == 0 else f".seed{seed}"
    path = cache / f"{sample.id}{suffix}.stage1.pkl"  # our own cache file (written below), not outside input
    if path.is_file():
        with open(path, "rb") as handle:
            return pickle.load(handle)  # noqa: S301
    tic = time.perf_counter()
    stage1 = _stage1(sample, sample_seed(seed, sample.id), config)
    with open(path, "wb") as handle:
        pickle.dump(stage1, handle)
    print(f"{sample.id}: Stage I {time.perf_counter() - tic:.0f} s", flush=True)
    return stage1


def main() -> None:
    """Run the benchmark (see the module docstring)."""
    from arthoi_bench import registry
    from arthoi_bench.api.result import HumanMotion
    from arthoi_bench.cli.main import _parse_options
    from arthoi_bench.methods.arthoi.human_stage import run_human_stage
    from arthoi_bench.methods.arthoi.method import SPEC, stage2_config
    from arthoi_bench.metrics.contact import CONTACT
    from arthoi_bench.metrics.motion import FOOT_SLIDING
    from arthoi_bench.metrics.penetration import PENETRATION

    raw = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=raw)
    parser.add_argument("--data-root", required=True, help="data root holding the dataset's default set")
    parser.add_argument("--dataset", default="synth-hoi", help="dataset with pose priors (default synth-hoi)")
    parser.add_argument("--samples", default=None, help="comma-separated sample ids (default: all)")
    parser.add_argument("--cache", required=True, help="folder for the cached Stage I results")
    parser.add_argument("--variants", default="prior,mesh,unsigned", help=f"comma-separated of {VARIANTS}")
    parser.add_argument("--seed", type=int, default=0, help="the method's seed (`arthoi-bench run --seed`)")
    parser.add_argument("-o", dest="overrides", action="append", default=[], help="arthoi option KEY=VALUE")
    args = parser.parse_args()
    variants = args.variants.split(",")
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        parser.error(f"unknown variants {unknown}; known: {list(VARIANTS)}")
    dataset = registry.get("datasets", args.dataset).open(Path(args.data_root), 0)
    ids = args.samples.split(",") if args.samples else list(dataset.ids())
    cache = Path(args.cache)
    cache.mkdir(parents=True, exist_ok=True)
    config = SPEC.resolve_config(None, _parse_options(args.overrides))
    table: dict[str, dict[str, dict[str, float | None]]] = {v: {} for v in variants}
    for sample_id in ids:
        sample = dataset.get(sample_id)
        stage1 = cached_stage1(cache, sample, args.seed, config)
        for variant in variants:
            if variant == "prior":
                prior = sample.pose_prior
                motion = HumanMotion(prior.body_model, dict(prior.params), dict(prior.constants))
            else:
                s2 = stage2_config(config, stage1["stage2_seed"])
                s2 = dataclasses.replace(
                    s2, collision_signed=variant.startswith("signed"),
                    collision_body=variant.endswith("body"), collision_mesh=variant.startswith("mesh"),
                )  # fmt: skip
                if variant == "signed-nofootprint":
                    s2 = dataclasses.replace(s2, collision_footprint_m=0.0)
                motion = run_human_stage(
                    sample.for_method(()), stage1["cloud"], stage1["part"], stage1["transforms"], s2,
                    np.random.default_rng(stage1["stage2_seed"]), human_gaussians=config.human_gaussians,
                    backend=config.backend, point_labels=stage1["result"].object_motion.point_labels,
                ).motion  # fmt: skip
            result = dataclasses.replace(stage1["result"], human_motion=motion)
            values = {
                name: metric.evaluate(result, sample, dict(metric.params)).values.get(key)
                for name, metric, key in (
                    ("contact", CONTACT, "contact_ratio"), ("penetration", PENETRATION, "ratio"),
                    ("foot_sliding", FOOT_SLIDING, "foot_sliding"),
                )
            }
            table[variant][sample_id] = values
            shown = {k: None if v is None else round(float(v), 5) for k, v in values.items()}
            print(f"{sample_id} {variant}: {shown}", flush=True)
    print("\nmeans over samples: contact %, penetration %, foot sliding cm")
    for variant, rows in table.items():
        means = [np.mean([r[k] for r in rows.values() if r[k] is not None]) for k in rows[ids[0]]]
        contact, penetration, sliding = (100 * m for m in means)
        print(f"  {variant:20s} {contact:6.2f}  {penetration:6.3f}  {sliding:6.3f}  (n={len(rows)})")
    (cache / "variants.json").write_text(json.dumps(table, indent=1))


if __name__ == "__main__":
    main()
