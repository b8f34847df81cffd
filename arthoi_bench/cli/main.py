"""``arthoi-bench`` command line: run, eval, report, ls, metric, synth, export, import.

Heavy modules are imported inside the commands so that ``--help`` and ``ls`` stay fast.
User errors print one line and exit with code 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from arthoi_bench import registry
from arthoi_bench.api.errors import ArthoiError, UserError
from arthoi_bench.api.method import suggest
from arthoi_bench.paths import resolve_data_root
from arthoi_bench.units import to_display

if TYPE_CHECKING:
    from arthoi_bench.store import RunDir

PROG = "arthoi-bench"


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error message and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser (documented options for every subcommand)."""
    parser = _Parser(
        prog=PROG,
        description="ArtHOI: articulated human-object interaction from monocular video, and its benchmark.",
        epilog="Conventions: docs/conventions.md. Plugins: docs/plugins.md. Data formats: docs/datasets.md.",
    )
    parser.add_argument("--quiet", "-q", action="store_true", help="no progress bars")
    # Also accepted after the subcommand (`arthoi-bench run -q ...`); SUPPRESS keeps the top-level value.
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument(
        "--quiet", "-q", action="store_true", default=argparse.SUPPRESS, help="no progress bars"
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND")

    run = sub.add_parser(
        "run",
        parents=[common],
        help="run a method on a dataset, store results, score them",
        description="Run a method on a dataset into runs/<dataset>/<method>/<ablation>/<run-id>/. "
        "A rerun with the same config resumes and skips finished samples.",
    )
    run.add_argument("--method", "-m", required=True, help="method name (see `arthoi-bench ls methods`)")
    run.add_argument(
        "--ablation",
        "-a",
        default=None,
        help="named variant of the method (see `arthoi-bench ls ablations`); default: full/first",
    )
    run.add_argument("--dataset", "-d", required=True, help="dataset name (see `arthoi-bench ls datasets`)")
    run.add_argument(
        "--samples",
        "-n",
        default=None,
        help="a number N (the first N samples) or comma-separated sample ids; default: all",
    )
    run.add_argument("--seed", type=int, default=0, help="seed of the method's randomness (default 0)")
    run.add_argument(
        "--data-seed",
        type=int,
        default=None,
        help="seed of a synthetic dataset's set (default: the dataset's default set)",
    )
    run.add_argument(
        "--data-root", default=None, help="data root (default: $ARTHOI_DATA, else ~/.cache/arthoi-bench/data)"
    )
    run.add_argument("--out", default="runs", help="runs root folder (default: ./runs)")
    run.add_argument("--run-id", default=None, help="run folder name (default: cfg-<hash of the config>)")
    run.add_argument(
        "-o",
        "--option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a method config field (repeatable; see `arthoi-bench ls options --method M`)",
    )
    run.add_argument("--metrics", default=None, help="comma-separated metric names (default: all registered)")
    run.add_argument("--no-eval", action="store_true", help="store results only; score later with `eval`")

    ev = sub.add_parser(
        "eval",
        parents=[common],
        help="(re)score the results of a run folder",
        description="Compute metrics for a run folder's stored results and write scores.json.",
    )
    ev.add_argument("run_dir", help="a run folder (runs/<dataset>/<method>/<ablation>/<run-id>)")
    ev.add_argument("--metrics", default=None, help="comma-separated metric names (default: all registered)")
    ev.add_argument(
        "--data-root", default=None, help="data root (default: $ARTHOI_DATA, else the one the run used)"
    )

    rep = sub.add_parser(
        "report",
        parents=[common],
        help="build the paper's tables from run folders",
        description="Build tables (Markdown, LaTeX booktabs, CSV) and plots from run folders; "
        "paper numbers appear as rows labelled 'reported in paper'.",
    )
    rep.add_argument(
        "run_dirs", nargs="*", default=["runs"], help="run folders or folders holding them (default: runs)"
    )
    rep.add_argument(
        "--format", choices=("md", "latex", "csv"), default="md", help="format printed to stdout"
    )
    rep.add_argument(
        "--out", default=None, help="folder for the table files and plots (default: <first run root>/report)"
    )
    rep.add_argument(
        "--table",
        action="append",
        choices=("capabilities", "interaction", "articulation", "rigid", "ablation", "human", "all"),
        default=None,
        help="paper table(s) to write in every format, plus the figures and report.html (repeatable; "
        "`human`: ours, joint errors against the ground-truth motion; `all`: the six tables); without it: "
        "the articulation and ablation tables and the rotation plot",
    )
    rep.add_argument(
        "--figure-format", choices=("png", "pdf"), default="png", help="with --table: also write PDF figures"
    )
    rep.add_argument("--no-html", action="store_true", help="with --table: no report.html")
    rep.add_argument(
        "--pool-seeds", action="store_true",
        help="one row per set of runs that differ only in the method seed (`run --seed`): the mean over the "
        "seeds ± the population std over the seeds (without it: one row per run, ± the std over samples)",
    )  # fmt: skip
    rep.add_argument(
        "--max-video-mb", type=float, default=40.0, help="video bytes report.html embeds, at most (MB)"
    )
    rep.add_argument("--max-samples", type=int, default=6, help="samples with videos in report.html")
    rep.add_argument(
        "--data-root", default=None, help="data root of the runs' datasets (GT contact, input videos)"
    )

    study = sub.add_parser(
        "study",
        parents=[common],
        help="blinded A/B user study: build the page from two runs, score the answers",
        description="`study make RUN_A RUN_B --out DIR` writes DIR/study.html (randomised left/right, "
        "blinded names; answers download as JSON) and DIR/key.json; `study score DIR...` turns the answer "
        "files in DIR/answers/ into the preference table (the paper's Table 5).",
    )
    study_sub = study.add_subparsers(dest="study_command", required=True, parser_class=_Parser,
                                     metavar="make|score")  # fmt: skip
    make = study_sub.add_parser("make", help="build the study page and its key from two run folders")
    make.add_argument("run_a", help="run folder of system A (its exports/<sample>/interaction.mp4)")
    make.add_argument("run_b", help="run folder of system B")
    make.add_argument("--out", required=True, help="study folder to write")
    make.add_argument("--seed", type=int, default=0, help="seed of trial order and left/right (default 0)")
    make.add_argument("--samples", default=None, help="comma-separated sample ids (default: all in both)")
    score = study_sub.add_parser("score", help="the preference table of study folders' answers")
    score.add_argument("study_dirs", nargs="+", help="study folders (key.json, answers/*.json)")
    score.add_argument("--format", choices=("md", "latex", "csv"), default="md", help="format printed")
    score.add_argument("--out", default=None, help="also write user_study.md/.tex/.csv here")

    ls = sub.add_parser(
        "ls", parents=[common], help="list methods, ablations, datasets, metrics or a method's options"
    )
    ls.add_argument("what", choices=("methods", "ablations", "datasets", "metrics", "options"))
    ls.add_argument("--method", "-m", default=None, help="restrict ablations/options to one method")

    metric = sub.add_parser(
        "metric",
        parents=[common],
        add_help=False,
        help="describe a metric: definition, unit, direction, parameters",
        description="`arthoi-bench metric NAME` (or `metric NAME --help`) prints the metric's definition.",
    )
    metric.add_argument("name", nargs="?", help="metric name (see `arthoi-bench ls metrics`)")
    metric.add_argument("-h", "--help", action="store_true", help="with NAME: describe it; alone: this help")

    synth = sub.add_parser(
        "synth",
        parents=[common],
        help="generate a synthetic dataset on disk",
        description="Generate (or reuse the cached) set of a synthetic dataset: "
        "`arthoi-bench synth -d D --out DIR` then `ARTHOI_DATA=DIR arthoi-bench run -d D ...`.",
    )
    synth.add_argument("--dataset", "-d", required=True, help="synthetic dataset name")
    synth.add_argument("--seed", type=int, default=None, help="set seed (default: the default set)")
    synth.add_argument(
        "--out", default=None, help="data root to write into (default: $ARTHOI_DATA or the user cache)"
    )
    synth.add_argument("--force", action="store_true", help="regenerate even when a valid cached set exists")

    export = sub.add_parser(
        "export",
        parents=[common],
        help="write videos, motion arrays and meshes of a run folder's results",
        description="For each chosen sample with a stored result, write <out>/<sample>/: interaction.mp4 "
        "(input video | render of the reconstruction), motion.npz (human and posed object per frame, "
        "world z-up metres) and frame_XXXXX.glb/.ply meshes of the chosen frames.",
    )
    export.add_argument("run_dir", help="a run folder (runs/<dataset>/<method>/<ablation>/<run-id>)")
    export.add_argument(
        "--samples",
        "-n",
        default=None,
        help="a number N (the first N stored results) or comma-separated sample ids; default: all stored",
    )
    export.add_argument(
        "--frames",
        default=None,
        help="comma-separated frame indices of the mesh files, negative from the end (default: 0,middle,-1); "
        "write --frames=-1,0 when the list starts with a minus",
    )
    export.add_argument("--out", default=None, help="output folder (default: <RUN_DIR>/exports)")
    export.add_argument(
        "--data-root", default=None, help="data root (default: $ARTHOI_DATA, else the one the run used)"
    )
    from arthoi_bench.cli.importing import add_parser as add_import_parser

    add_import_parser(sub, common)  # `arthoi-bench import --from NAME PATH --dataset D`
    return parser


def _parse_options(pairs: Sequence[str]) -> dict[str, str]:
    options = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise UserError(f"option '{pair}' is not of the form key=value")
        options[key.strip()] = value.strip()
    return options


def _select_samples(all_ids: list[str], selection: str | None) -> list[str]:
    if selection is None:
        return all_ids
    if selection.isdigit():
        count = int(selection)
        if count < 1:
            raise UserError("--samples must be a positive number or a list of ids")
        return all_ids[:count]
    chosen = [s.strip() for s in selection.split(",") if s.strip()]
    for sample_id in chosen:
        if sample_id not in all_ids:
            raise UserError(f"unknown sample '{sample_id}'{suggest(sample_id, all_ids)}")
    return chosen


def _metric_specs(selection: str | None):
    names = (
        registry.names("metrics")
        if selection is None
        else [n.strip() for n in selection.split(",") if n.strip()]
    )
    return [registry.get_metric(name) for name in names]


def _open_dataset(name: str, data_root: Path, seed: int | None, generate: bool, show_progress: bool):
    """Open a dataset; with ``generate``, a synthetic set that is missing or stale is generated first.

    Stale: written by another generator or format version (``DatasetSpec.is_current``); running on it
    would score a method on data the current toolkit no longer makes. ``eval`` opens without
    ``generate`` and checks the run's dataset fingerprint instead.
    """
    from arthoi_bench.api.errors import DatasetMissingError

    spec = registry.get_dataset(name)
    seed = spec.default_seed if seed is None else seed
    try:
        dataset = spec.open(data_root, seed)
    except DatasetMissingError:
        if not (spec.synthetic and generate):
            raise
        reason = "no set"
    else:
        if not (generate and spec.is_current is not None and not spec.is_current(data_root, seed)):
            return dataset
        reason = "the cached set is from another generator or format version"
    print(
        f"{name}: {reason} for seed {seed} under {data_root}; generating it (cached for later runs)",
        file=sys.stderr,
    )
    spec.generate(data_root, seed, show_progress=show_progress, force=True)
    return spec.open(data_root, seed)


def _print_scores(scores: dict) -> None:
    for key, entry in scores["metrics"].items():
        if entry["status"] != "ok":
            print(f"  {key:22s} n/a ({entry['reason']})")
            continue
        shown = []
        for name, value in entry["values"].items():
            shown_value, unit = to_display(value, entry.get("value_units", {}).get(name, entry["unit"]))
            unit = "" if unit in ("count", "") else f" {unit}"
            shown.append(f"{name} {shown_value:.3g}{unit}" if shown_value is not None else f"{name} n/a")
        print(f"  {key:22s} " + ", ".join(shown) + f"  (n={entry['n_ok']})")


def cmd_run(args: argparse.Namespace) -> int:
    """``arthoi-bench run``."""
    from arthoi_bench.runner import evaluate_run, run_method
    from arthoi_bench.store import open_run

    spec = registry.get_method(args.method)
    ablation = args.ablation or spec.default_ablation
    config = spec.resolve_config(ablation, _parse_options(args.option))
    metrics = [] if args.no_eval else _metric_specs(args.metrics)
    data_root = resolve_data_root(args.data_root)
    show = not args.quiet
    dataset = _open_dataset(args.dataset, data_root, args.data_seed, generate=True, show_progress=show)
    sample_ids = _select_samples(dataset.ids(), args.samples)
    identity = {
        "method": spec.name,
        "ablation": ablation,
        "config": dataclasses.asdict(config),
        "seed": args.seed,
        "dataset": dataset.fingerprint(),
        "uses_ground_truth": list(spec.uses_ground_truth),
    }
    run = open_run(
        Path(args.out), identity, {"data_root": str(data_root), "method_kind": spec.kind}, args.run_id
    )
    with run.lock():
        start = time.perf_counter()
        computed = run_method(spec, ablation, config, dataset, sample_ids, args.seed, run, show_progress=show)
        skipped = len(sample_ids) - len(computed)
        print(
            f"{spec.name}/{ablation} on {dataset.name}: {len(computed)} samples run, {skipped} already done "
            f"({time.perf_counter() - start:.1f} s) -> {run.path}"
        )
        scores = evaluate_run(run, dataset, metrics, sample_ids, show_progress=show) if metrics else None
    if scores is not None:
        _print_scores(scores)
    return 0


def _open_run_dataset(run: RunDir, data_root: str | None, show_progress: bool) -> Any:
    """The dataset a run folder was made on (``data_root``, else the run's own), checked by fingerprint."""
    config = run.read_config()
    identity = config["identity"]
    root = resolve_data_root(data_root, fallback=config.get("data_root"))
    dataset = _open_dataset(
        identity["dataset"]["name"], root, identity["dataset"].get("seed"), False, show_progress
    )
    if dataset.fingerprint() != identity["dataset"]:
        raise UserError(
            f"{run.path}: the dataset at {dataset.root} differs from the one this run used "
            f"({dataset.fingerprint()} vs {identity['dataset']})"
        )
    return dataset


def cmd_eval(args: argparse.Namespace) -> int:
    """``arthoi-bench eval``."""
    from arthoi_bench.runner import evaluate_run
    from arthoi_bench.store import RunDir

    run = RunDir(Path(args.run_dir))
    dataset = _open_run_dataset(run, args.data_root, not args.quiet)
    with run.lock():
        scores = evaluate_run(run, dataset, _metric_specs(args.metrics), show_progress=not args.quiet)
    print(f"scored {scores['run']['n_samples']} samples -> {run.scores_path}")
    _print_scores(scores)
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    """``arthoi-bench report``."""
    from arthoi_bench.reports.articulation import build_report
    from arthoi_bench.store import find_runs

    runs = find_runs([Path(p) for p in args.run_dirs])
    if not runs:
        raise UserError(f"no run folders (with scores.json) under {', '.join(args.run_dirs)}")
    out = Path(args.out) if args.out else Path(args.run_dirs[0]) / "report"
    if args.table:
        from arthoi_bench.cli.reporting import cmd_report_tables

        return cmd_report_tables(args, [r.path for r in runs], out)
    texts = build_report([r.path for r in runs], out, pool_seeds=args.pool_seeds)
    print(texts[args.format])
    print(f"\n(wrote tables and plots to {out})", file=sys.stderr)
    return 0


def cmd_study(args: argparse.Namespace) -> int:
    """``arthoi-bench study make|score`` (implemented in :mod:`arthoi_bench.cli.reporting`)."""
    from arthoi_bench.cli.reporting import cmd_study as run_study

    return run_study(args)


def cmd_ls(args: argparse.Namespace) -> int:
    """``arthoi-bench ls``."""
    if args.what in ("ablations", "options"):
        names = [args.method] if args.method else registry.names("methods")
        for name in names:
            spec = registry.get_method(name)
            print(f"{spec.name}:")
            if args.what == "ablations":
                for ablation, info in spec.ablations.items():
                    overrides = ", ".join(f"{k}={v}" for k, v in info.overrides.items()) or "-"
                    print(f"  {ablation:12s} {info.description}  [{overrides}]")
            else:
                for field_name, default, help_text in spec.options_help():
                    print(f"  {field_name:24s} default {default:10s} {help_text}")
        return 0
    kind = args.what
    for name in registry.names(kind):
        spec = registry.get(kind, name)
        mark = ""
        if kind == "methods" and spec.uses_ground_truth:
            mark = f"  [uses GT: {', '.join(spec.uses_ground_truth)}]"
        if kind == "metrics":
            direction = "higher" if spec.higher_is_better else "lower"
            mark = f"  [{spec.unit}, {direction} is better, v{spec.version}]"
        print(f"{name:18s} {spec.description}{mark}")
    return 0


def cmd_synth(args: argparse.Namespace) -> int:
    """``arthoi-bench synth``."""
    spec = registry.get_dataset(args.dataset)
    if not spec.synthetic:
        raise UserError(f"dataset '{spec.name}' is not synthetic; it cannot be generated")
    root = resolve_data_root(args.out)
    seed = spec.default_seed if args.seed is None else args.seed
    start = time.perf_counter()
    path = spec.generate(root, seed, show_progress=not args.quiet, force=args.force)
    dataset = spec.open(root, seed)
    print(
        f"{spec.name} (seed {seed}): {len(dataset.ids())} samples at {path} "
        f"({time.perf_counter() - start:.1f} s)"
    )
    return 0


def cmd_metric(args: argparse.Namespace) -> int:
    """``arthoi-bench metric NAME [--help]``."""
    if args.name is None:
        if args.help:
            print(
                "usage: arthoi-bench metric NAME [--help]\n\nDescribe a metric: its definition, unit, "
                "direction and parameters. Names: `arthoi-bench ls metrics`."
            )
            return 0
        raise UserError("give a metric name (see `arthoi-bench ls metrics`)")
    spec = registry.get_metric(args.name)
    direction = "higher is better" if spec.higher_is_better else "lower is better"
    print(f"{spec.name} (version {spec.version}): {direction}; stored in SI unit '{spec.unit}'")
    for key, unit in spec.value_units.items():
        print(f"  value '{key}' is in '{unit}'")
    print(f"\n{spec.description}\n")
    print(f"requires: {', '.join(spec.requires) or '-'}")
    print(f"headline values: {', '.join(spec.headline) or '-'}")
    params = ", ".join(f"{k}={v!r}" for k, v in spec.params.items()) or "-"
    print(f"parameters (defaults): {params}")
    print("reports show rad as degrees, m as cm and ratios as %; records keep SI values (docs/metrics.md)")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    """``arthoi-bench export``."""
    from arthoi_bench.render.export import export_sample, parse_frame_list, resolve_frames
    from arthoi_bench.store import RunDir, check_name

    run = RunDir(Path(args.run_dir))
    frames = None if args.frames is None else parse_frame_list(args.frames)
    dataset = _open_run_dataset(run, args.data_root, not args.quiet)
    all_ids = dataset.ids()
    stored = [s for s in all_ids if run.has_result(s)]
    if args.samples is None or args.samples.isdigit():
        if not stored:
            raise UserError(f"{run.path}: no stored results to export")
        sample_ids = _select_samples(stored, args.samples)
    else:
        sample_ids = _select_samples(all_ids, args.samples)
        missing = [s for s in sample_ids if not run.has_result(s)]
        if missing:
            raise UserError(f"{run.path}: no stored result for sample '{missing[0]}'")
    out = Path(args.out) if args.out else run.path / "exports"
    results = {sample_id: run.load_result(sample_id) for sample_id in sample_ids}
    for sample_id, result in results.items():  # every sample's frames first: a bad --frames writes nothing
        resolve_frames(frames, result.n_frames, f"sample '{sample_id}'")
    for sample_id, result in results.items():
        sample = dataset.get(sample_id)
        result.validate(where=str(run.result_stem(sample_id)), n_points=len(sample.canonical_object.points))
        folder = out / check_name("sample id", sample_id)
        written = export_sample(result, sample, folder, frames=frames, show_progress=not args.quiet)
        print(f"{sample_id}: {', '.join(written)} -> {folder}")
    return 0


def cmd_import(args: argparse.Namespace) -> int:
    """``arthoi-bench import`` (implemented in :mod:`arthoi_bench.cli.importing`)."""
    from arthoi_bench.cli import importing

    return importing.cmd_import(args)


COMMANDS = {
    "run": cmd_run,
    "eval": cmd_eval,
    "report": cmd_report,
    "study": cmd_study,
    "ls": cmd_ls,
    "metric": cmd_metric,
    "synth": cmd_synth,
    "export": cmd_export,
    "import": cmd_import,
}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``arthoi-bench`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except ArthoiError as exc:
        print(f"{PROG} {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            f"{PROG}: interrupted; finished samples are kept, rerun the same command to resume",
            file=sys.stderr,
        )
        return 130


if __name__ == "__main__":
    sys.exit(main())
