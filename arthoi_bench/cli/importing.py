"""``arthoi-bench import --from NAME PATH --dataset D``: another method's native outputs → a run folder.

``PATH`` holds one folder per sample, named by the dataset's sample id (``PATH/<sample-id>/``), with the
files of the adapter's native layout (docs/baselines.md). Each folder is converted by the adapter (a
registered :class:`~arthoi_bench.api.method.MethodSpec` of kind ``"adapter"`` whose ``run`` implements
:class:`NativeImporter`), checked against the sample (frame count, canonical points), and stored with the
run store's atomic writers in ``runs/<dataset>/<adapter>/imported/<run-id>/``, then scored like ``run``.

The run's identity (hashed into the run id) holds the adapter, its version and options, the dataset
fingerprint and the resolved source path; each result records the digest of the files it came from.
Rerunning the same import resumes: samples already imported from the same files are skipped; a sample
whose files changed since is refused unless ``--force`` re-imports it (over the stored result).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from arthoi_bench import registry
from arthoi_bench.api.errors import UserError, ValidationError
from arthoi_bench.api.method import MethodSpec, suggest
from arthoi_bench.api.result import HOIResult
from arthoi_bench.api.sample import Sample
from arthoi_bench.paths import resolve_data_root

#: Diagnostics keys every imported result carries.
SOURCE_KEYS: tuple[str, ...] = ("import_source", "import_source_digest", "import_adapter_version")


@runtime_checkable
class NativeImporter(Protocol):
    """What an adapter spec's ``run`` provides besides refusing to run."""

    name: str
    version: str

    def import_sample(self, folder: Path, sample: Sample, config: Any) -> HOIResult:
        """Convert one sample folder of native files into a checked result."""

    def source_digest(self, folder: Path) -> str:
        """Content hash of the files in ``folder``."""


def add_parser(sub: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    """Add the ``import`` subcommand to the CLI's subparsers."""
    imp = sub.add_parser(
        "import",
        parents=[common],
        help="convert a baseline's native outputs into a run folder and score it",
        description="Convert another method's outputs (PATH/<sample-id>/ folders in the adapter's native "
        "layout, docs/baselines.md) into results in runs/<dataset>/<adapter>/imported/<run-id>/, then "
        "score them. Adapters: `arthoi-bench ls methods` (kind adapter).",
    )
    imp.add_argument("--from", dest="adapter", required=True, help="adapter name, e.g. chois, lingo, d3d-hoi")
    imp.add_argument("path", help="folder holding one folder of native files per sample id")
    imp.add_argument("--dataset", "-d", required=True, help="dataset the outputs answer")
    imp.add_argument(
        "--samples", "-n", default=None,
        help="comma-separated sample ids (default: every dataset sample with a folder under PATH)",
    )  # fmt: skip
    imp.add_argument("--data-seed", type=int, default=None, help="seed of a synthetic dataset's set")
    imp.add_argument(
        "--data-root", default=None, help="data root (default: $ARTHOI_DATA, else ~/.cache/arthoi-bench/data)"
    )
    imp.add_argument("--out", default="runs", help="runs root folder (default: ./runs)")
    imp.add_argument("--run-id", default=None, help="run folder name (default: cfg-<hash of the import>)")
    imp.add_argument(
        "-o", "--option", action="append", default=[], metavar="KEY=VALUE",
        help="adapter option (see `arthoi-bench ls options --method NAME`)",
    )  # fmt: skip
    imp.add_argument("--force", action="store_true", help="re-import samples whose results are stored")
    imp.add_argument("--metrics", default=None, help="comma-separated metric names (default: all registered)")
    imp.add_argument("--no-eval", action="store_true", help="store results only; score later with `eval`")


def adapter_of(name: str) -> tuple[MethodSpec, NativeImporter]:
    """The adapter spec named ``name`` and its importer.

    Raises:
        UserError: unknown name, or a method that is not an adapter (with the adapters' names).
    """
    spec = registry.get_method(name)
    if spec.kind != "adapter" or not isinstance(spec.run, NativeImporter):
        adapters = [n for n in registry.names("methods") if registry.get_method(n).kind == "adapter"]
        raise UserError(
            f"method '{name}' is not an adapter of native outputs; use `arthoi-bench run` for it "
            f"(adapters: {', '.join(adapters) or 'none installed'})"
        )
    return spec, spec.run


def sample_folders(source: Path, dataset_ids: list[str], selection: str | None) -> dict[str, Path]:
    """The sample id → native folder pairs to import.

    Raises:
        UserError: ``source`` is not a folder, a chosen sample has no folder, or none matches (naming
            folders that are no sample id of the dataset).
    """
    if not source.is_dir():
        raise UserError(f"{source}: no such folder of native outputs")
    if selection is not None:
        chosen = [s.strip() for s in selection.split(",") if s.strip()]
        for sample_id in chosen:
            if sample_id not in dataset_ids:
                raise UserError(f"unknown sample '{sample_id}'{suggest(sample_id, dataset_ids)}")
            if not (source / sample_id).is_dir():
                raise UserError(f"{source / sample_id}: no folder for sample '{sample_id}'")
        return {sample_id: source / sample_id for sample_id in chosen}
    found = {s: source / s for s in dataset_ids if (source / s).is_dir()}
    if not found:
        others = sorted(p.name for p in source.iterdir() if p.is_dir())[:5]
        hint = f"; its folders {others} are no sample ids" if others else ""
        raise UserError(
            f"{source}: no folder named after a sample of the dataset{hint} "
            f"(expected PATH/<sample-id>/, e.g. {dataset_ids[0] if dataset_ids else '-'})"
        )
    unknown = sorted(p.name for p in source.iterdir() if p.is_dir() and p.name not in dataset_ids)
    if unknown:
        print(
            f"import: skipping folders that are no sample id of the dataset: {unknown[:5]}", file=sys.stderr
        )
    return found


def import_one(
    spec: MethodSpec, importer: NativeImporter, config: Any, folder: Path, sample: Sample
) -> HOIResult:
    """Convert one sample folder into the stored form of its result (method, ablation, source diagnostics).

    Raises:
        ValidationError: the result does not fit the sample (frame count, canonical points), naming the
            folder and the field.
    """
    start = time.perf_counter()
    result = importer.import_sample(folder, sample.for_method(spec.uses_ground_truth), config)
    if result.n_frames != sample.n_frames:
        raise ValidationError(
            f"{folder}: field 'n_frames' is {result.n_frames}, sample '{sample.id}' has {sample.n_frames}"
        )
    diagnostics = {
        **result.diagnostics,
        "import_source": str(folder.resolve()),
        "import_source_digest": importer.source_digest(folder),
        "import_adapter_version": importer.version,
    }
    result = dataclasses.replace(
        result, sample_id=sample.id, method=spec.name, ablation=spec.default_ablation,
        timings={**result.timings, "import": time.perf_counter() - start}, diagnostics=diagnostics,
    )  # fmt: skip
    result.validate(where=str(folder), n_points=len(sample.canonical_object.points))
    return result


def cmd_import(args: argparse.Namespace) -> int:
    """``arthoi-bench import``."""
    from arthoi_bench.cli.main import _metric_specs, _open_dataset, _parse_options, _print_scores
    from arthoi_bench.runner import evaluate_run, progress_bar
    from arthoi_bench.store import open_run

    spec, importer = adapter_of(args.adapter)
    ablation = spec.default_ablation
    config = spec.resolve_config(ablation, _parse_options(args.option))
    metrics = [] if args.no_eval else _metric_specs(args.metrics)
    data_root = resolve_data_root(args.data_root)
    show = not args.quiet
    dataset = _open_dataset(args.dataset, data_root, args.data_seed, generate=True, show_progress=show)
    source = Path(args.path).expanduser().resolve()
    folders = sample_folders(source, dataset.ids(), args.samples)
    identity = {
        "method": spec.name,
        "ablation": ablation,
        "config": dataclasses.asdict(config),
        "seed": 0,
        "dataset": dataset.fingerprint(),
        "uses_ground_truth": list(spec.uses_ground_truth),
        "import": {"source": str(source), "adapter_version": importer.version},
    }
    extra = {"data_root": str(data_root), "method_kind": spec.kind}
    run = open_run(Path(args.out), identity, extra, args.run_id)
    imported, skipped = [], []
    with run.lock():
        run.log(f"import {spec.name} (adapter v{importer.version}) from {source}: {len(folders)} samples")
        for sample_id, folder in progress_bar(folders.items(), f"import {spec.name}", len(folders), show):
            if run.has_result(sample_id) and not args.force:
                try:
                    stored = run.load_result(sample_id).diagnostics.get("import_source_digest")
                except ValidationError as exc:  # as `run` does: a corrupt result is redone, and logged
                    run.log(f"re-importing {sample_id}: stored result unreadable ({exc})")
                    stored = None
                if stored is not None and stored == importer.source_digest(folder):
                    skipped.append(sample_id)
                    continue
                if stored is not None:
                    raise UserError(
                        f"{run.result_stem(sample_id)}: already imported from other files than {folder} "
                        "holds now; rerun with --force to replace it (or choose another --run-id)"
                    )
            result = import_one(spec, importer, config, folder, dataset.get(sample_id))
            run.save_result(result)
            run.log(f"imported {sample_id} from {folder}")
            imported.append(sample_id)
        print(
            f"{spec.name} on {dataset.name}: {len(imported)} samples imported, {len(skipped)} already there "
            f"-> {run.path}"
        )
        sample_ids = list(folders)
        scores = evaluate_run(run, dataset, metrics, sample_ids, show_progress=show) if metrics else None
    if scores is not None:
        _print_scores(scores)
    return 0
