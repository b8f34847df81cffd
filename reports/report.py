"""Every paper table, the figures and the HTML page from a set of run folders (``report --table``).

Which runs go in which table (each table also lists the paper's rows, labelled "reported in paper"):

* ``capabilities`` (Table 1): every method the registry knows, from its declared capabilities.
* ``interaction`` (Table 2): runs that scored some interaction metric (X-CLIP, smoothness, foot sliding,
  contact, penetration) with status ok, on datasets other than the rigid-object ones.
* ``articulation`` (Table 3): runs that have ``rotation_error`` scores.
* ``rigid`` (Table 4): as ``interaction``, on the rigid-object datasets (:data:`RIGID_DATASETS`).
* ``ablation`` (Table 6): the runs of ``arthoi`` (every ablation).
* ``human`` (ours, no paper rows): runs that scored ``human_joint_error`` with status ok (samples with a
  ground-truth human motion): joint errors beside contact %.

A table without matching runs is still written, with the paper's rows and a note saying so. Figures
(PNG, plus PDF on request): per-frame rotation error, contact timelines (ground truth from the dataset
samples when a loader is given), ablation bars, penetration-depth histogram. The HTML page embeds the
tables, the PNG figures and per sample the input video beside each method's ``exports/<sample>/
interaction.mp4``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from arthoi_bench.api.errors import ArthoiError, UserError
from arthoi_bench.api.sample import Sample
from arthoi_bench.fileio import atomic_write_text, atomic_write_with
from arthoi_bench.reports import figures as figs
from arthoi_bench.reports.articulation import (
    ABLATION_COLUMNS,
    FORMATS,
    RunScores,
    build_ablation_table,
    build_articulation_table,
    build_metric_table,
    choose_versions,
    find_run_dirs,
    load_run_scores,
)
from arthoi_bench.reports.capabilities import build_capability_table
from arthoi_bench.reports.html import DEFAULT_MAX_VIDEO_BYTES, SampleVideos, Video, build_html, write_html
from arthoi_bench.reports.interaction import (
    HUMAN_METRICS,
    INTERACTION_METRICS,
    build_human_table,
    build_interaction_table,
    build_rigid_table,
)
from arthoi_bench.reports.paper_numbers import ABLATION
from arthoi_bench.reports.tables import Table, render_csv, render_latex, render_markdown

#: Table names of ``report --table``, in the paper's order (then ours, ``human``); ``all`` is every one.
TABLES: tuple[str, ...] = ("capabilities", "interaction", "articulation", "rigid", "ablation", "human")
#: Datasets whose runs form the rigid-object table.
RIGID_DATASETS: tuple[str, ...] = ("synth-rigid",)
RENDERERS: dict[str, Callable[[Table], str]] = {
    "md": render_markdown, "latex": render_latex, "csv": render_csv,
}  # fmt: skip
FIGURE_NAMES: dict[str, str] = {
    "rotation_error": "rotation_error_per_frame",
    "contact": "contact_timelines",
    "ablation": "ablation_bars",
    "penetration": "penetration_depth_hist",
}
HTML_NAME = "report.html"
#: Samples shown with videos in the HTML page, at most.
DEFAULT_MAX_SAMPLES = 6

#: ``loader(run, sample_id) -> Sample`` (may raise :class:`ArthoiError`): a run's dataset sample.
SampleLoader = Callable[[RunScores, str], Sample]


@dataclass
class ReportOutput:
    """What :func:`build_tables_report` wrote.

    Attributes:
        texts: format → the tables' text, concatenated in table order (what the CLI prints).
        tables: table name → the table.
        files: every file written, in order.
        warnings: things a user should know (a missing video, an unloadable dataset).
    """

    texts: dict[str, str] = field(default_factory=dict)
    tables: dict[str, Table] = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)


def parse_tables(names: Iterable[str]) -> list[str]:
    """Table names in the paper's order (``all`` expands); unknown names raise :class:`UserError`."""
    chosen: set[str] = set()
    for name in names:
        if name == "all":
            chosen |= set(TABLES)
        elif name in TABLES:
            chosen.add(name)
        else:
            raise UserError(f"unknown table '{name}'; known: {', '.join(TABLES)}, all")
    return [t for t in TABLES if t in chosen]


def _has_ok(run: RunScores, metrics: Sequence[str]) -> bool:
    return any(e.get("metric") in metrics and e.get("status", "ok") == "ok" for e in run.metrics.values())


def select_runs(
    runs: Sequence[RunScores], rigid_datasets: Sequence[str] = RIGID_DATASETS, method: str = "arthoi"
) -> dict[str, list[RunScores]]:
    """The runs of each run-based table (see the module docstring for the rules)."""
    interaction = [r for r in runs if _has_ok(r, INTERACTION_METRICS)]
    return {
        "interaction": [r for r in interaction if r.run["dataset"] not in rigid_datasets],
        "articulation": [r for r in runs if r.versions("rotation_error")],
        "rigid": [r for r in interaction if r.run["dataset"] in rigid_datasets],
        "ablation": [r for r in runs if r.run.get("method") == method],
        "human": [r for r in runs if _has_ok(r, HUMAN_METRICS)],
    }


def _with_note(table: Table, note: str) -> Table:
    return replace(table, notes=(note, *table.notes))


def _build_table(
    name: str, runs: Sequence[RunScores], versions: Mapping[str, int] | None, pool_seeds: bool = False
) -> Table:
    paths = [r.path for r in runs]
    if name == "capabilities":
        return build_capability_table()
    if name == "interaction":
        table = build_interaction_table(paths, versions, pool_seeds=pool_seeds)
    elif name == "articulation":
        table = build_articulation_table(paths, versions, pool_seeds=pool_seeds)
    elif name == "rigid":
        table = build_rigid_table(paths, versions, pool_seeds=pool_seeds)
    elif name == "human":
        table = build_human_table(paths, versions, pool_seeds=pool_seeds)
    elif runs:
        table = build_ablation_table(paths, versions, pool_seeds=pool_seeds)
    else:
        table = build_metric_table([], ABLATION_COLUMNS, ABLATION, "Ablations of arthoi", "tab:ablation")
    if not runs:
        table = _with_note(table, f"No run among the report's run folders fits the {name} table.")
    return table


def build_tables_report(
    run_dirs: Iterable[Path | str],
    out_dir: Path | str,
    tables: Sequence[str] = ("all",),
    formats: Sequence[str] = ("md", "latex", "csv"),
    metric_versions: Mapping[str, int] | None = None,
    figure_formats: Sequence[str] = ("png",),
    html: bool = True,
    sample_loader: SampleLoader | None = None,
    max_video_bytes: int = DEFAULT_MAX_VIDEO_BYTES,
    max_samples: int = DEFAULT_MAX_SAMPLES,
    rigid_datasets: Sequence[str] = RIGID_DATASETS,
    pool_seeds: bool = False,
) -> ReportOutput:
    """Write the chosen tables in every format, the figures and (with ``html``) the HTML page.

    Files in ``out_dir``: ``<table>.{md,tex,csv}``; ``rotation_error_per_frame``, ``contact_timelines``,
    ``ablation_bars``, ``penetration_depth_hist`` as ``.png`` (and ``.pdf`` when asked); ``report.html``;
    ``videos/<sample>.input.mp4`` (the input videos the page embeds).

    Args:
        run_dirs: run folders, or folders holding them.
        out_dir: output folder (created).
        tables: table names (:data:`TABLES`) or ``"all"``.
        formats: table formats, any of ``md``, ``latex``, ``csv``.
        metric_versions: pinned metric versions when runs hold several.
        figure_formats: ``png`` (always written, the page embeds it) and/or ``pdf``.
        html: write ``report.html``.
        sample_loader: opens a run's dataset sample (GT contact frames, input videos); None: the
            timelines show no ground truth and the page no input video.
        max_video_bytes: video byte budget of the page.
        max_samples: samples with videos in the page, at most.
        rigid_datasets: datasets whose runs form the rigid table.
        pool_seeds: in every run table, one row per set of runs that differ only in the method seed (the
            mean over the seeds ± the std over the seeds); the figures keep one entry per run.

    Returns:
        The :class:`ReportOutput`.

    Raises:
        UserError: unknown table or format, no runs, or mixed metric versions.
    """
    names = parse_tables(tables)
    unknown = [f for f in formats if f not in FORMATS]
    unknown += [f for f in figure_formats if f not in figs.FIGURE_FORMATS]
    if unknown:
        raise UserError(
            f"unknown formats {unknown}; tables: {list(FORMATS)}, figures: {list(figs.FIGURE_FORMATS)}"
        )
    runs = sorted((load_run_scores(p) for p in find_run_dirs(run_dirs)), key=lambda r: r.sort_key)
    selected = select_runs(runs, rigid_datasets)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    output = ReportOutput(texts={f: "" for f in formats})
    for name in names:
        table = _build_table(name, selected.get(name, []), metric_versions, pool_seeds)
        output.tables[name] = table
        for fmt in formats:
            text = RENDERERS[fmt](table)
            path = out_dir / f"{name}{FORMATS[fmt]}"
            atomic_write_text(path, text)
            output.files.append(path)
            output.texts[fmt] += ("\n" if output.texts[fmt] else "") + text

    loader = _CachingLoader(sample_loader, output.warnings)
    figure_files = _write_figures(runs, selected, out_dir, set(figure_formats) | {"png"}, metric_versions,
                                  loader, output)  # fmt: skip
    if html:
        samples = _sample_videos(selected, out_dir, loader, max_samples, output)
        listing = ", ".join(str(r.path) for r in runs)
        page = build_html(
            "arthoi-bench report", [output.tables[n] for n in names],
            [(caption, path) for caption, path in figure_files], samples, max_video_bytes,
            notes=[f"{len(runs)} run folders: {listing}"],
        )  # fmt: skip
        output.files.append(write_html(out_dir / HTML_NAME, page))
    return output


class _CachingLoader:
    """The sample loader, each (run, sample) loaded once; failures become warnings (once per run)."""

    def __init__(self, loader: SampleLoader | None, warnings: list[str]) -> None:
        self.loader, self.warnings = loader, warnings
        self.cache: dict[tuple[Path, str], Sample | None] = {}
        self.failed: dict[Path, str] = {}

    def __call__(self, run: RunScores, sample_id: str) -> Sample | None:
        key = (run.path, sample_id)
        if self.loader is None or run.path in self.failed:
            return None
        if key not in self.cache:
            try:
                self.cache[key] = self.loader(run, sample_id)
            except ArthoiError as exc:
                self.failed[run.path] = str(exc)
                self.warnings.append(f"{run.path}: dataset sample '{sample_id}' unavailable ({exc})")
                self.cache[key] = None
        return self.cache[key]

    def reason(self, run: RunScores) -> str:
        """Why this run's samples are unavailable."""
        if self.loader is None:
            return "no dataset loader given"
        return self.failed.get(run.path, "dataset sample unavailable")


def _write_figures(
    runs: Sequence[RunScores],
    selected: Mapping[str, Sequence[RunScores]],
    out_dir: Path,
    formats: set[str],
    metric_versions: Mapping[str, int] | None,
    loader: _CachingLoader,
    output: ReportOutput,
) -> list[tuple[str, Path]]:
    """Draw the four figures (PNG, plus the other ``formats`` from the same drawing); (caption, PNG) pairs."""
    from arthoi_bench.reports.plots import plot_rotation_error_per_frame

    also = [f for f in figs.FIGURE_FORMATS if f in formats and f != "png"]
    human_runs = [*selected["interaction"], *selected["rigid"]]
    versions = choose_versions(runs, ["contact", "penetration"], metric_versions)
    contact_v, penetration_v = versions.get("contact", 1), versions.get("penetration", 1)
    gt_contact: dict[str, np.ndarray | None] = {}
    for run in human_runs:
        for sample_id in figs.contact_series(run, contact_v):
            if gt_contact.get(sample_id) is None:
                sample = loader(run, sample_id)
                truth = sample.ground_truth if sample is not None else None
                gt_contact[sample_id] = None if truth is None else truth.contact_frames
    ablation = output.tables.get("ablation")
    if ablation is None:
        ablation = _build_table("ablation", selected["ablation"], metric_versions)
    rotation_runs = [r.path for r in selected["articulation"]] or [r.path for r in runs]
    draws: dict[str, tuple[str, Callable[[Path], Path]]] = {
        "rotation_error": ("Rotation error per frame (mean ± 1 std over samples and parts)",
                           lambda p: plot_rotation_error_per_frame(rotation_runs, p, metric_versions, also)),
        "contact": ("Wrist contact per frame: ground truth vs methods",
                    lambda p: figs.plot_contact_timelines(human_runs, p, contact_v, gt_contact, also)),
        "ablation": ("Ablations (measured rows of the ablation table)",
                     lambda p: figs.plot_ablation_bars(ablation, p, also)),
        "penetration": ("Penetration depth per frame",
                        lambda p: figs.plot_penetration_histogram(human_runs, p, penetration_v, also)),
    }  # fmt: skip
    pngs = []
    for key, (caption, draw) in draws.items():
        path = draw(out_dir / f"{FIGURE_NAMES[key]}.png")
        output.files += [path] + [path.with_suffix(f".{fmt}") for fmt in also]
        pngs.append((caption, path))
    return pngs


def _sample_videos(
    selected: Mapping[str, Sequence[RunScores]],
    out_dir: Path,
    loader: _CachingLoader,
    max_samples: int,
    output: ReportOutput,
) -> list[SampleVideos]:
    """Per sample of the human runs (or else of every run): the input video, then each run's export."""
    from arthoi_bench.store import check_name

    human = {r.path: r for r in [*selected["interaction"], *selected["rigid"]]}
    runs = list(human.values()) or list({r.path: r for rs in selected.values() for r in rs}.values())
    by_sample: dict[str, list[RunScores]] = {}
    for run in runs:
        for sample_id in run.run.get("samples") or []:
            by_sample.setdefault(str(sample_id), []).append(run)
    chosen = sorted(by_sample)[:max_samples]
    if len(by_sample) > max_samples:
        output.warnings.append(f"HTML page: videos of {len(by_sample) - max_samples} more samples left out")
    out = []
    for sample_id in chosen:
        sample_runs = by_sample[sample_id]
        videos = [_input_video(sample_id, sample_runs, out_dir, loader, output)]
        for run in sample_runs:
            path = run.path / "exports" / check_name("sample id", sample_id) / "interaction.mp4"
            missing = ""
            if not path.is_file():
                missing = f"not exported; run `arthoi-bench export {run.path} --samples {sample_id}`"
                output.warnings.append(f"{run.path}: {sample_id}: {missing}")
            videos.append(Video(figs.run_label(run), path if path.is_file() else None, missing))
        out.append(SampleVideos(sample_id, tuple(videos)))
    return out


def _input_video(
    sample_id: str, runs: Sequence[RunScores], out_dir: Path, loader: _CachingLoader, output: ReportOutput
) -> Video:
    """The sample's input video (``videos/<sample>.input.mp4``), from the first run whose sample loads."""
    from arthoi_bench.render.mesh_video import write_mp4
    from arthoi_bench.store import check_name

    for run in runs:
        sample = loader(run, sample_id)
        if sample is not None:
            path = out_dir / "videos" / f"{check_name('sample id', sample_id)}.input.mp4"
            frames, fps = np.asarray(sample.video, np.uint8), float(sample.fps)
            atomic_write_with(path, lambda tmp, frames=frames, fps=fps: write_mp4(frames, tmp, fps=fps))
            output.files.append(path)
            return Video("input video", path)
    reason = loader.reason(runs[0]) if runs else "no run"
    return Video("input video", None, f"input video unavailable ({reason})")
