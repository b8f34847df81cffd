"""The articulation table (the paper's Table 3) from stored run folders, plus the per-frame plot.

Inputs are run folders ``runs/<dataset>/<method>/<ablation>/<run-id>/``; only their ``scores.json``
(run identity and the aggregated values of each metric) is read for the table, and
``metrics/rotation_error@v<N>.jsonl`` for the plot. Values in the scores are SI; they are converted for
display by :func:`arthoi_bench.units.to_display` only.

One measured row per run folder, then the paper's rows (:mod:`arthoi_bench.reports.paper_numbers`),
which are labelled as reported and never take part in the bold "best" comparison. Runs of methods that
read 3D ground truth (``uses_ground_truth`` non-empty) carry a † footnote. A column never mixes metric
versions: :func:`build_articulation_table` raises :class:`UserError` instead.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from arthoi_bench.api.errors import UserError, ValidationError
from arthoi_bench.fileio import atomic_write_text
from arthoi_bench.reports.paper_numbers import ABLATION, ARTICULATION, PaperTable
from arthoi_bench.reports.tables import Cell, Column, Row, Table, render_csv, render_latex, render_markdown
from arthoi_bench.store import RunDir, find_runs
from arthoi_bench.units import to_display

#: Data seed of the built-in datasets' default sets; other seeds are shown in the row label.
DEFAULT_DATA_SEED = 0
#: CSV ``source`` of a reference run's row (a method of kind ``reference``: the ground truth replayed).
REFERENCE_SOURCE = "reference (ground truth replayed)"
#: ``build_report`` output formats → file suffix.
FORMATS: dict[str, str] = {"md": ".md", "latex": ".tex", "csv": ".csv"}
PLOT_NAME = "rotation_error_per_frame.png"


@dataclass(frozen=True)
class MetricColumn:
    """A value column drawn from one key of one metric's aggregated values.

    Attributes:
        column: the displayed column (unit is the display unit).
        metric: metric name in ``scores.json``.
        value_key: key in the metric's ``values``.
        si_unit: unit of the stored value (``"rad"``, ``"m"``, ``"ratio"``).
        optional: shown only when some run has the metric at all.
        missing_reason: footnote when the metric is ok but this value is None.
        sample_std: print ``mean ± std`` where the std is the population std over the run's samples of
            the per-sample value (for metrics whose run value is the mean of per-sample values), read
            from ``metrics/<metric>@v<N>.jsonl``; runs with fewer than two scored samples show the mean.
    """

    column: Column
    metric: str
    value_key: str
    si_unit: str
    optional: bool = False
    missing_reason: str = ""
    sample_std: bool = False


def _metric_column(key: str, name: str, metric: str, value_key: str, si_unit: str, direction: str | None,
                   fmt: str = "{:.2f}", optional: bool = False, missing_reason: str = "",
                   sample_std: bool = False) -> MetricColumn:
    _, display_unit = to_display(None, si_unit)
    column = Column(key, name, display_unit, direction, fmt)  # type: ignore[arg-type]
    return MetricColumn(column, metric, value_key, si_unit, optional, missing_reason, sample_std)


#: The articulation table's columns, in order. Keys ``rot_mean/max/min`` are shared with the paper rows.
ARTICULATION_COLUMNS: tuple[MetricColumn, ...] = (
    _metric_column("rot_mean", "Rot mean", "rotation_error", "mean", "rad", "down"),
    _metric_column("rot_max", "Rot max", "rotation_error", "max", "rad", "down"),
    _metric_column("rot_min", "Rot min", "rotation_error", "min", "rad", "down"),
    _metric_column("rot_median", "Rot median", "rotation_error", "median", "rad", "down"),
    _metric_column("rot_std", "Rot std", "rotation_error", "std", "rad", None),
    _metric_column("axis_angle", "Axis ang.", "axis_error", "axis_angle", "rad", "down", optional=True,
                   missing_reason="axis_error: no estimated axis"),
    _metric_column("axis_distance", "Axis dist.", "axis_error", "axis_distance", "m", "down", optional=True,
                   missing_reason="axis_error: no revolute part with an estimated axis"),
    _metric_column("type_accuracy", "Type acc.", "axis_error", "type_accuracy", "ratio", "up", "{:.1f}",
                   optional=True),
    _metric_column("trans_mean", "Trans. err", "translation_error", "mean", "m", "down", optional=True,
                   missing_reason="translation_error: no value"),
)

#: The ablation table's columns (the paper's Table 6): keys shared with its paper rows.
ABLATION_COLUMNS: tuple[MetricColumn, ...] = (
    _metric_column("xclip", "X-CLIP", "xclip", "xclip", "score", "up", "{:.3f}"),
    _metric_column("foot_sliding", "Foot sliding", "foot_sliding", "foot_sliding", "m", "down"),
    _metric_column("contact", "Contact", "contact", "contact_ratio", "ratio", "up"),
    _metric_column("rot_mean", "Rot mean", "rotation_error", "mean", "rad", "down"),
    _metric_column("rot_max", "Rot max", "rotation_error", "max", "rad", "down"),
    _metric_column("rot_min", "Rot min", "rotation_error", "min", "rad", "down"),
)

LABEL_NAMES = ("Method", "Ablation", "Dataset", "N")


# ---------------------------------------------------------------------------------------- run folders
@dataclass(frozen=True)
class RunScores:
    """The ``scores.json`` of one run folder.

    Attributes:
        path: the run folder.
        run: the ``run`` block (dataset, data_seed, method, ablation, run_id, n_samples, uses_ground_truth …).
        metrics: ``"<name>@v<N>"`` → entry (metric, version, unit, status, reason, n_ok, n_total, values).
    """

    path: Path
    run: Mapping[str, Any]
    metrics: Mapping[str, Mapping[str, Any]]

    def versions(self, metric: str) -> dict[int, Mapping[str, Any]]:
        """Entries of one metric by version (usually one)."""
        return {int(e["version"]): e for e in self.metrics.values() if e.get("metric") == metric}

    @property
    def is_reference(self) -> bool:
        """True for a run of a method of kind ``reference`` (the ground truth replayed, not a method)."""
        return self.run.get("method_kind") == "reference"

    @property
    def sort_key(self) -> tuple[str, ...]:
        """Deterministic row order: dataset, data seed, method, ablation, run id (then the path, for ties)."""
        run = self.run
        seed = run.get("data_seed")
        seed_key = f"{seed:012d}" if isinstance(seed, int) and seed >= 0 else str(seed)
        keys = (run["dataset"], seed_key, run["method"], run["ablation"], run["run_id"], self.path)
        return tuple(str(k) for k in keys)


def find_run_dirs(paths: Iterable[Path | str]) -> list[Path]:
    """Run folders named by ``paths``.

    Each path is a run folder (it holds ``scores.json``) or a folder searched recursively for them
    (e.g. ``runs/`` or ``runs/synth-artic``).

    Args:
        paths: folders.

    Returns:
        Run folders, resolved, deduplicated and sorted.

    Raises:
        UserError: a path is missing or holds no scored run.
    """
    found: set[Path] = set()
    for path in map(Path, paths):
        runs = find_runs([path])  # the store's discovery rule, checked per path to name the empty one
        if not runs:
            raise UserError(f"{path}: no scores.json in or below it (run `arthoi-bench eval` first)")
        found |= {run.path.resolve() for run in runs}
    return sorted(found)


def load_run_scores(run_dir: Path | str) -> RunScores:
    """Read and check a run folder's ``scores.json``.

    Raises:
        ValidationError: the file is missing, corrupt, or lacks a required field (named in the message).
    """
    run = RunDir(Path(run_dir))
    path, doc = run.scores_path, run.read_scores()
    if not (isinstance(doc, dict) and all(isinstance(doc.get(k), dict) for k in ("run", "metrics"))):
        raise ValidationError(f"{path}: expected an object with 'run' and 'metrics' objects")
    for name in ("dataset", "method", "ablation", "run_id"):
        if name not in doc["run"]:
            raise ValidationError(f"{path}: field 'run.{name}' is missing")
    for key, entry in doc["metrics"].items():
        if not isinstance(entry, dict) or "metric" not in entry or "version" not in entry:
            raise ValidationError(f"{path}: metric entry '{key}' lacks 'metric' or 'version'")
    return RunScores(Path(run_dir), doc["run"], doc["metrics"])


def choose_versions(
    runs: Sequence[RunScores], metrics: Iterable[str], pinned: Mapping[str, int] | None = None
) -> dict[str, int]:
    """The one version of each metric a report column shows.

    Args:
        runs: the runs of the report.
        metrics: metric names the report shows.
        pinned: metric → version chosen by the caller (runs without it show "n/a").

    Returns:
        metric → version, for metrics present in some run (or pinned).

    Raises:
        UserError: the runs hold several versions of a metric and none is pinned.
    """
    pinned = dict(pinned or {})
    chosen: dict[str, int] = {}
    for metric in metrics:
        if metric in pinned:
            chosen[metric] = int(pinned[metric])
            continue
        by_version: dict[int, list[str]] = {}
        for run in runs:
            for version in run.versions(metric):
                by_version.setdefault(version, []).append(str(run.path))
        if len(by_version) > 1:
            listing = "; ".join(f"v{v}: {', '.join(paths)}" for v, paths in sorted(by_version.items()))
            raise UserError(
                f"the runs mix versions of metric '{metric}' ({listing}); a column shows one version: "
                f"re-evaluate the runs or pin one (metric_versions={{'{metric}': N}})"
            )
        if by_version:
            chosen[metric] = next(iter(by_version))
    return chosen


# ---------------------------------------------------------------------------------------------- table
def _dataset_label(run: Mapping[str, Any]) -> str:
    seed = run.get("data_seed")
    label = str(run["dataset"])
    return label if seed in (None, DEFAULT_DATA_SEED) else f"{label} (seed {seed})"


def _cell(run: RunScores, spec: MetricColumn, version: int | None) -> Cell:
    entries = run.versions(spec.metric)
    entry = entries.get(version) if version is not None else None
    if entry is None:
        if entries:
            have = ", ".join(f"v{v}" for v in sorted(entries))
            return Cell.na(f"{spec.metric}: run has {have} only, the table shows v{version}")
        return Cell.na(f"{spec.metric}: not computed for this run")
    if entry.get("status", "ok") != "ok":
        return Cell.na(f"{spec.metric}: {entry.get('reason') or entry.get('status')}")
    raw = entry.get("values", {}).get(spec.value_key)
    if raw is None:
        return Cell.na(spec.missing_reason or f"{spec.metric}: no '{spec.value_key}' value")
    value, _ = to_display(float(raw), spec.si_unit)
    n_ok, n_total = entry.get("n_ok"), entry.get("n_total")
    note = f"{spec.metric}: scored on {n_ok} of {n_total} samples" if n_ok != n_total else ""
    std = sample_std(run, spec.metric, int(version), spec.value_key) if spec.sample_std else None  # type: ignore[arg-type]
    return Cell(value, note, None if std is None else to_display(std, spec.si_unit)[0])


def sample_values(run: RunScores, metric: str, version: int, value_key: str) -> dict[str, float]:
    """Per-sample values of one metric of a run: sample id → SI value, from its ``"ok"`` records.

    Only the run's own samples (``run.samples`` in ``scores.json``, when listed) count: the records
    file can hold records of samples scored earlier.

    Args:
        run: the run's scores.
        metric: metric name.
        version: its version.
        value_key: key in each record's ``values``.

    Returns:
        Values in sample-id order; samples whose record is not ok or lacks the value are left out.
    """
    records = RunDir(run.path).read_metric_records(f"{metric}@v{version}")
    samples = run.run.get("samples")
    wanted = set(samples) if isinstance(samples, list) else None
    out = {}
    for sample_id in sorted(records):
        record, _digest = records[sample_id]
        value = record.values.get(value_key)
        if record.status == "ok" and value is not None and (wanted is None or sample_id in wanted):
            out[sample_id] = float(value)
    return out


def sample_std(run: RunScores, metric: str, version: int, value_key: str) -> float | None:
    """Population std (SI) over a run's samples of one per-sample value; None with fewer than 2 samples."""
    values = list(sample_values(run, metric, version, value_key).values())
    return float(np.std(values)) if len(values) >= 2 else None


def build_articulation_table(
    run_dirs: Iterable[Path | str],
    metric_versions: Mapping[str, int] | None = None,
    paper: PaperTable | None = ARTICULATION,
    pool_seeds: bool = False,
) -> Table:
    """Build the articulation table of the given runs plus the paper's reported rows.

    Args:
        run_dirs: run folders, or folders holding them (see :func:`find_run_dirs`).
        metric_versions: pin a metric's version (e.g. ``{"rotation_error": 2}``) when runs hold several.
        paper: the paper table whose rows follow the measured ones (None: measured rows only).
        pool_seeds: one row per set of runs that differ only in the method seed (mean ± std over seeds).

    Returns:
        The table: rotation columns always; axis, type and translation columns when some run has them.

    Raises:
        UserError: no run found, or a column would mix metric versions.
    """
    notes = [
        "errors per ground-truth moving part and frame t >= 1, pooled over the frames of all samples of a",
        "run; std is the population std.",
    ]
    return build_metric_table(
        run_dirs, ARTICULATION_COLUMNS, paper, "Articulated object dynamics (monocular)", "tab:articulation",
        notes, metric_versions, pool_seeds=pool_seeds,
    )  # fmt: skip


def build_ablation_table(
    run_dirs: Iterable[Path | str],
    metric_versions: Mapping[str, int] | None = None,
    method: str = "arthoi",
    paper: PaperTable | None = ABLATION,
    pool_seeds: bool = False,
) -> Table:
    """The ablation table (the paper's Table 6) of ``method``'s runs, plus the paper's rows.

    Args:
        run_dirs: run folders, or folders holding them; runs of other methods are left out.
        metric_versions: pinned metric versions.
        method: whose ablations to list.
        paper: the paper table whose rows follow (None: measured rows only).
        pool_seeds: one row per set of runs that differ only in the method seed (mean ± std over seeds).

    Raises:
        UserError: no run of ``method``, or a column would mix metric versions.
    """
    chosen = [p for p in find_run_dirs(run_dirs) if load_run_scores(p).run.get("method") == method]
    if not chosen:
        raise UserError(f"no runs of method '{method}' among {list(run_dirs)}")
    notes = ["interaction columns need a human (synth-hoi); rotation errors as in the articulation table."]
    if paper is not None:
        notes.append("The paper does not state its foot-sliding unit: its values are printed as they stand.")
    return build_metric_table(
        chosen, ABLATION_COLUMNS, paper, f"Ablations of {method}", "tab:ablation", notes, metric_versions,
        pool_seeds=pool_seeds,
    )


def build_metric_table(
    run_dirs: Iterable[Path | str],
    columns: Sequence[MetricColumn],
    paper: PaperTable | None,
    title: str,
    latex_label: str,
    notes: Sequence[str] = (),
    metric_versions: Mapping[str, int] | None = None,
    extra_columns: Sequence[tuple[Column, Callable[[RunScores], Cell]]] = (),
    pool_seeds: bool = False,
) -> Table:
    """One measured row per run folder (columns from its ``scores.json``), then the paper's rows.

    Args:
        run_dirs: run folders, or folders holding them.
        columns: the value columns (optional ones shown only when some run has their metric).
        paper: the paper table whose rows follow the measured ones, or None.
        title: the table's title.
        latex_label: its LaTeX label.
        notes: notes on the measured rows (after the list of metric versions).
        metric_versions: pinned metric versions.
        extra_columns: columns not drawn from a metric, put before ``columns``: (column, the cell of a
            run); paper rows fill them by column key like the others.
        pool_seeds: runs that differ only in the method seed (``run --seed``) become one row, the mean
            over the seeds of each run's value ± the population std over the seeds (:func:`seed_groups`).

    Raises:
        UserError: no run found, or a column would mix metric versions.
    """
    runs = sorted(  # references (the ground truth replayed) after the methods they are read against
        (load_run_scores(p) for p in find_run_dirs(run_dirs)), key=lambda r: (r.is_reference, r.sort_key)
    )
    metric_names = list(dict.fromkeys(spec.metric for spec in columns))
    versions = choose_versions(runs, metric_names, metric_versions)
    specs = [s for s in columns if not s.optional or any(r.versions(s.metric) for r in runs)]

    gt_users: dict[str, set[str]] = {}
    rows: list[Row] = []
    groups = seed_groups(runs) if pool_seeds else [[run] for run in runs]
    for group in groups:
        run = group[0]
        info = run.run
        uses = tuple(info.get("uses_ground_truth") or ())
        if uses:
            gt_users.setdefault(", ".join(uses), set()).add(str(info["method"]))
        n_samples = str(info.get("n_samples", ""))
        ablation = str(info["ablation"])
        if len(group) > 1:
            ablation += f" (seeds {', '.join(str(r.run.get('seed')) for r in group)})"
        labels = (str(info["method"]), ablation, _dataset_label(info), n_samples)
        cells = {column.key: cell_of(run) for column, cell_of in extra_columns}
        for spec in specs:
            seeds_cells = [(r.run.get("seed"), _cell(r, spec, versions.get(spec.metric))) for r in group]
            cells[spec.column.key] = _pooled_cell(seeds_cells)
        rows.append(Row(  # a reference (the ground truth replayed) takes no best value
            labels, cells, measured=True, source=REFERENCE_SOURCE if run.is_reference else "measured",
            markers=("dag",) if uses else (), ranked=not run.is_reference,
        ))  # fmt: skip
    rows = _disambiguate(rows, [group[0] for group in groups])
    if paper is not None:
        for paper_row in paper.rows:
            cells = {key: Cell(value) for key, value in paper_row.values.items()}
            rows.append(Row((paper_row.method, "", paper.source, ""), cells, measured=False,
                            source="reported in paper", group=1))

    markers = {}
    if gt_users:
        if len(gt_users) == 1:
            markers["dag"] = f"uses 3D ground truth: {next(iter(gt_users))}"
        else:
            parts = "; ".join(f"{', '.join(sorted(m))}: {fields}" for fields, m in sorted(gt_users.items()))
            markers["dag"] = f"uses 3D ground truth ({parts})"
    shown = ", ".join(f"{m} v{v}" for m, v in versions.items() if any(s.metric == m for s in specs))
    all_notes = [f"Measured ({shown or 'no metrics'}): " + " ".join(notes)] if notes else []
    if any(len(group) > 1 for group in groups):
        all_notes.append(
            "Rows '(seeds …)': runs that differ only in the method seed, pooled: the mean over the seeds of "
            "each run's value, ± the population std over the seeds (not over the samples)."
        )
    references = sorted({str(r.run["method"]) for r in runs if r.is_reference})
    if references:
        all_notes.append(
            f"{', '.join(references)}: a reference, not a method (the samples' ground truth replayed and "
            "scored like a result): what the metrics give the truth on these data; never bold."
        )
    if paper is not None:
        all_notes.append(f"Paper rows: {paper.citation}; copied, not re-measured, never bold.")
    return Table(
        title=title,
        label_names=LABEL_NAMES,
        columns=tuple(c for c, _ in extra_columns) + tuple(s.column for s in specs),
        rows=tuple(rows),
        markers=markers,
        notes=tuple(all_notes),
        latex_label=latex_label,
    )


def _disambiguate(rows: list[Row], runs: Sequence[RunScores]) -> list[Row]:
    """Append the run id to the ablation label of rows whose labels would otherwise coincide."""
    counts: dict[tuple[str, ...], int] = {}
    for row in rows:
        counts[row.labels] = counts.get(row.labels, 0) + 1
    out = []
    for row, run in zip(rows, runs, strict=True):
        if counts[row.labels] > 1:
            labels = (row.labels[0], f"{row.labels[1]} [{run.run['run_id']}]", *row.labels[2:])
            row = replace(row, labels=labels)
        out.append(row)
    return out


def _identity_without_seed(run: RunScores) -> str:
    """The run's identity (``config.yaml``: method, ablation, config, dataset) without the method seed."""
    identity = dict(RunDir(run.path).read_config().get("identity") or {})
    identity.pop("seed", None)
    return json.dumps(identity, sort_keys=True, default=str)


def seed_groups(runs: Sequence[RunScores]) -> list[list[RunScores]]:
    """Runs grouped by identity without the method seed, in the order of their first run.

    Within a group the runs are sorted by seed; two runs of one seed (the same identity under two run
    ids) are never pooled: each such run stays a group of its own.

    Args:
        runs: the runs of a table (their ``config.yaml`` is read).

    Returns:
        The groups (a run whose identity no other run shares is a group of one).
    """
    by_identity: dict[str, list[RunScores]] = {}
    for run in runs:
        by_identity.setdefault(_identity_without_seed(run), []).append(run)
    groups: list[list[RunScores]] = []
    for members in by_identity.values():
        seeds = [r.run.get("seed") for r in members]
        if len(members) > 1 and None not in seeds and len(set(seeds)) == len(members):
            groups.append(sorted(members, key=lambda r: int(r.run.get("seed") or 0)))
        else:
            groups.extend([member] for member in members)
    order = {id(run): i for i, run in enumerate(runs)}
    return sorted(groups, key=lambda group: min(order[id(r)] for r in group))


def _pooled_cell(cells: Sequence[tuple[Any, Cell]]) -> Cell:
    """One cell from the same column of several seeds' runs: mean ± population std over the seeds.

    Args:
        cells: (seed, cell) per run; a single cell is returned as it is.

    Returns:
        n/a (naming the seed) when some seed's cell is n/a, else the mean over seeds with the std over
        seeds; the members' notes (a metric scored on fewer samples) are kept, each named by its seed.
    """
    if len(cells) == 1:
        return cells[0][1]
    missing = [(seed, cell) for seed, cell in cells if cell.value is None]
    if missing:
        seed, cell = missing[0]
        return Cell.na(f"seed {seed}: {cell.note or 'no value'}")
    values = [float(cell.value) for _, cell in cells]  # type: ignore[arg-type]
    notes = "; ".join(f"seed {seed}: {cell.note}" for seed, cell in cells if cell.note)
    return Cell(float(np.mean(values)), notes, float(np.std(values)))


# --------------------------------------------------------------------------------------------- report
def build_report(
    run_dirs: Iterable[Path | str],
    out_dir: Path | str,
    formats: Sequence[str] = ("md", "latex", "csv"),
    metric_versions: Mapping[str, int] | None = None,
    pool_seeds: bool = False,
) -> dict[str, str]:
    """Write the articulation table, the per-frame plot and (with ``arthoi`` runs) the ablation table.

    Files: ``articulation.{md,tex,csv}`` (those in ``formats``), ``rotation_error_per_frame.png``,
    ``ablation.{md,tex,csv}``.

    Args:
        run_dirs: run folders, or folders holding them.
        out_dir: output folder (created).
        formats: any of ``"md"``, ``"latex"``, ``"csv"``.
        metric_versions: pinned metric versions (see :func:`build_articulation_table`).
        pool_seeds: one row per set of runs that differ only in the method seed (mean ± std over seeds).

    Returns:
        The text by format (the CLI prints the one asked for): the articulation table, then the ablation
        table when there is one.

    Raises:
        UserError: an unknown format, no runs, or mixed metric versions.
    """
    from arthoi_bench.reports.plots import plot_rotation_error_per_frame  # matplotlib only when plotting

    unknown = [f for f in formats if f not in FORMATS]
    if unknown:
        raise UserError(f"unknown report formats {unknown}; known: {list(FORMATS)}")
    run_dirs = find_run_dirs(run_dirs)
    table = build_articulation_table(run_dirs, metric_versions, pool_seeds=pool_seeds)
    renderers = {"md": render_markdown, "latex": render_latex, "csv": render_csv}
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    texts = {name: renderers[name](table) for name in formats}
    for name, text in texts.items():
        atomic_write_text(out_dir / f"articulation{FORMATS[name]}", text)
    if any(load_run_scores(p).run.get("method") == "arthoi" for p in run_dirs):
        ablation = build_ablation_table(run_dirs, metric_versions, pool_seeds=pool_seeds)
        for name in formats:
            text = renderers[name](ablation)
            atomic_write_text(out_dir / f"ablation{FORMATS[name]}", text)
            texts[name] = texts[name] + "\n" + text
    plot_rotation_error_per_frame(run_dirs, out_dir / PLOT_NAME, metric_versions)
    return texts
