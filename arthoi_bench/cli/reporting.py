"""``arthoi-bench report --table …`` and ``arthoi-bench study make|score``: the commands' implementation.

The argument parsers live in :mod:`arthoi_bench.cli.main`; heavy modules (matplotlib, PyAV) are imported
here, inside the commands.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from arthoi_bench.api.errors import UserError


def make_sample_loader(data_root: str | None) -> Any:
    """A ``loader(run, sample_id) -> Sample`` that opens each run's dataset once, checked by fingerprint.

    Args:
        data_root: ``--data-root`` (default: ``$ARTHOI_DATA``, else the root the run used).
    """
    from arthoi_bench.cli.main import _open_run_dataset
    from arthoi_bench.store import RunDir

    datasets: dict[Path, Any] = {}

    def load(run: Any, sample_id: str) -> Any:
        if run.path not in datasets:
            datasets[run.path] = _open_run_dataset(RunDir(run.path), data_root, False)
        return datasets[run.path].get(sample_id)

    return load


def cmd_report_tables(args: argparse.Namespace, run_paths: list[Path], out: Path) -> int:
    """``arthoi-bench report --table NAME|all``: tables in every format, figures, the HTML page."""
    from arthoi_bench.reports.report import build_tables_report

    figure_formats = ["png"] + (["pdf"] if args.figure_format == "pdf" else [])
    output = build_tables_report(
        run_paths,
        out,
        tables=args.table,
        figure_formats=figure_formats,
        html=not args.no_html,
        sample_loader=make_sample_loader(args.data_root),
        max_video_bytes=int(args.max_video_mb * 2**20),
        max_samples=args.max_samples,
        pool_seeds=args.pool_seeds,
    )
    print(output.texts[args.format], end="")
    for warning in output.warnings:
        print(f"note: {warning}", file=sys.stderr)
    print(f"\n(wrote {len(output.files)} files to {out})", file=sys.stderr)
    return 0


def cmd_study(args: argparse.Namespace) -> int:
    """``arthoi-bench study make RUN_A RUN_B --out DIR`` / ``study score DIR [DIR ...]``."""
    if args.study_command == "make":
        from arthoi_bench.reports.study import make_study

        samples = None if args.samples is None else [s.strip() for s in args.samples.split(",") if s.strip()]
        files = make_study(args.run_a, args.run_b, args.out, seed=args.seed, samples=samples)
        if files.skipped:
            print(f"note: samples without both exported videos left out: {', '.join(files.skipped)}",
                  file=sys.stderr)  # fmt: skip
        print(f"{files.n_trials} trials -> {files.page} (blinded; the key is {files.key}); "
              f"put the participants' answer files in {Path(args.out) / 'answers'}")  # fmt: skip
        return 0
    if args.study_command == "score":
        from arthoi_bench.fileio import atomic_write_text
        from arthoi_bench.reports.articulation import FORMATS
        from arthoi_bench.reports.report import RENDERERS
        from arthoi_bench.reports.study import score_studies

        table = score_studies(args.study_dirs)
        if args.out:
            out = Path(args.out)
            out.mkdir(parents=True, exist_ok=True)
            for fmt, render in RENDERERS.items():
                atomic_write_text(out / f"user_study{FORMATS[fmt]}", render(table))
            print(f"(wrote user_study.md/.tex/.csv to {out})", file=sys.stderr)
        print(RENDERERS[args.format](table), end="")
        return 0
    raise UserError(f"unknown study command '{args.study_command}'")  # argparse prevents this
