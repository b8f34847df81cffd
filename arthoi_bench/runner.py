"""Run a method over a dataset into a run folder, resumably, then score it.

The runner is the only place where samples meet methods: it hands each method
``sample.for_method(spec.uses_ground_truth)``, so ground truth a method did not declare never reaches it.
"""

from __future__ import annotations

import dataclasses
import sys
import time
import zlib
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from arthoi_bench.api.dataset import Dataset
from arthoi_bench.api.errors import UserError, ValidationError
from arthoi_bench.api.method import MethodSpec
from arthoi_bench.api.metric import MetricRecord, MetricSpec
from arthoi_bench.api.result import HOIResult
from arthoi_bench.store import RunDir

T = TypeVar("T")


def sample_seed(seed: int, sample_id: str) -> int:
    """Per-sample seed from the run seed and the sample id (independent of order, so resume is exact)."""
    return int(np.random.SeedSequence([seed, zlib.crc32(sample_id.encode())]).generate_state(1)[0])


@dataclass
class Context:
    """The :class:`~arthoi_bench.api.method.RunContext` the runner gives a method for one sample."""

    seed: int
    run: RunDir | None = None
    show_progress: bool = True
    artifacts: Path | None = None
    rng: np.random.Generator = field(init=False)

    def __post_init__(self) -> None:
        self.rng = np.random.default_rng(self.seed)

    def log(self, message: str) -> None:
        """Append to the run log."""
        if self.run is not None:
            self.run.log(message)

    def track(self, iterable: Iterable[T], description: str, total: int | None = None) -> Iterator[T]:
        """A nested progress bar (stderr) unless progress is off."""
        return iter(progress_bar(iterable, description, total, self.show_progress, leave=False))


def progress_bar(
    iterable: Iterable[T], description: str, total: int | None, enabled: bool, leave: bool = True
):
    """Tqdm on stderr, or the bare iterable when disabled."""
    if not enabled:
        return iterable
    from tqdm import tqdm

    return tqdm(iterable, desc=description, total=total, leave=leave, file=sys.stderr, dynamic_ncols=True)


def run_method(
    spec: MethodSpec,
    ablation: str,
    config: Any,
    dataset: Dataset,
    sample_ids: Sequence[str],
    seed: int,
    run: RunDir,
    show_progress: bool = True,
) -> list[str]:
    """Run ``spec`` on each sample not yet in ``run`` and store its result.

    Returns:
        The ids that were computed in this call (finished ones are skipped).
    """
    computed = []
    run.log(f"run {spec.name}/{ablation} on {len(sample_ids)} samples of {dataset.name}")
    for sample_id in progress_bar(sample_ids, f"{spec.name}/{ablation}", len(sample_ids), show_progress):
        if run.has_result(sample_id):
            try:
                run.load_result(sample_id)
                continue
            except ValidationError as exc:
                # A corrupt result is recomputed, never silently scored; say so in the log.
                run.log(f"recomputing {sample_id}: stored result unreadable ({exc})")
        sample = dataset.get(sample_id)
        ctx = Context(
            seed=sample_seed(seed, sample_id), run=run, show_progress=show_progress,
            artifacts=run.artifact_dir(sample_id),
        )  # fmt: skip
        start = time.perf_counter()
        result = spec.run(sample.for_method(spec.uses_ground_truth), config, ctx)
        elapsed = time.perf_counter() - start
        if not isinstance(result, HOIResult):
            raise TypeError(f"method '{spec.name}' returned {type(result).__name__}, not HOIResult")
        if result.sample_id != sample_id or result.n_frames != sample.n_frames:
            raise ValidationError(
                f"method '{spec.name}' on '{sample_id}': result is for '{result.sample_id}' with "
                f"{result.n_frames} frames, the sample has {sample.n_frames}"
            )
        result = dataclasses.replace(
            result, method=spec.name, ablation=ablation, timings={**result.timings, "total": elapsed}
        )
        result.validate(n_points=len(sample.canonical_object.points))
        run.save_result(result)
        run.log(f"done {sample_id} in {elapsed:.2f} s")
        computed.append(sample_id)
    return computed


def evaluate_run(
    run: RunDir,
    dataset: Dataset,
    metrics: Sequence[MetricSpec],
    sample_ids: Sequence[str] | None = None,
    show_progress: bool = True,
) -> dict[str, Any]:
    """Score the stored results of ``run`` and write ``metrics/*.jsonl`` and ``scores.json``.

    Records are cached per sample against the result's content hash and the metric's version and
    parameters: re-evaluating recomputes only what changed.

    Args:
        run: the run folder.
        dataset: the dataset the results answer (with ground truth).
        metrics: metric specs to compute.
        sample_ids: which samples to score; default all stored results.
        show_progress: show a progress bar.

    Returns:
        The scores document written to ``scores.json``.
    """
    sample_ids = list(sample_ids) if sample_ids is not None else run.result_ids()
    missing = [s for s in sample_ids if not run.has_result(s)]
    if missing:
        raise UserError(f"{run.path}: no results for samples {missing[:5]}{' …' if len(missing) > 5 else ''}")
    cached = {spec.key: run.read_metric_records(spec.key) for spec in metrics}
    records: dict[str, dict[str, tuple[MetricRecord, str]]] = {
        spec.key: dict(cached[spec.key]) for spec in metrics
    }
    for sample_id in progress_bar(sample_ids, "evaluate", len(sample_ids), show_progress):
        digest = run.result_digest(sample_id)
        todo = [
            spec
            for spec in metrics
            if not (
                sample_id in cached[spec.key]
                and cached[spec.key][sample_id][1] == digest
                and cached[spec.key][sample_id][0].params == dict(spec.params)
            )
        ]
        if not todo:
            continue
        sample = dataset.get(sample_id)
        result = run.load_result(sample_id, n_points=len(sample.canonical_object.points))
        for spec in todo:
            records[spec.key][sample_id] = (spec.evaluate(result, sample, dict(spec.params)), digest)
    config = run.read_config()
    identity = config["identity"]
    scores: dict[str, Any] = {
        "run": {
            "dataset": identity["dataset"]["name"],
            "dataset_version": identity["dataset"].get("version"),
            "data_seed": identity["dataset"].get("seed"),
            "method": identity["method"],
            "ablation": identity["ablation"],
            "run_id": run.path.name,
            "seed": identity.get("seed"),
            "n_samples": len(sample_ids),
            "samples": sample_ids,
            "uses_ground_truth": identity.get("uses_ground_truth", []),
            "method_kind": config.get("method_kind", "method"),
        },
        "metrics": {},
    }
    for spec in metrics:
        run.write_metric_records(spec.key, records[spec.key].values())
        chosen = [records[spec.key][s][0] for s in sample_ids]
        ok = [r for r in chosen if r.status == "ok"]
        entry: dict[str, Any] = {
            "metric": spec.name,
            "version": spec.version,
            "unit": spec.unit,
            "higher_is_better": spec.higher_is_better,
            "value_units": dict(spec.value_units),
            "params": dict(spec.params),
            "n_ok": len(ok),
            "n_total": len(chosen),
            "values": {},
            "status": "ok",
            "reason": "",
        }
        if ok:
            entry["values"] = spec.aggregate(ok)
        else:
            reasons = sorted({r.reason for r in chosen if r.reason})
            entry["status"] = chosen[0].status if chosen else "not_applicable"
            entry["reason"] = "; ".join(reasons) or "no samples"
        scores["metrics"][spec.key] = entry
    # Scoring a subset of metrics keeps the other metrics' scores of the same samples.
    if run.scores_path.is_file():
        previous = run.read_scores()
        if previous.get("run", {}).get("samples") == sample_ids:
            scores["metrics"] = {**previous.get("metrics", {}), **scores["metrics"]}
    run.write_scores(scores)
    run.log(f"scored {len(sample_ids)} samples with {', '.join(s.key for s in metrics)}")
    return scores
