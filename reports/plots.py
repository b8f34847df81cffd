"""Report figures (matplotlib, Agg backend, deterministic bytes for the same inputs and versions).

Determinism: the figure is drawn with matplotlib's default style (a user's ``matplotlibrc`` cannot
change it), at a fixed size and dpi, and saved by :func:`arthoi_bench.reports.figures.save_figure`
(no "Software" entry or time stamp). The other figures are in :mod:`arthoi_bench.reports.figures`.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np

from arthoi_bench.reports.articulation import choose_versions, find_run_dirs, load_run_scores
from arthoi_bench.reports.figures import save_figure
from arthoi_bench.store import RunDir
from arthoi_bench.units import to_display

#: Figure size in inches and resolution: 800 × 450 pixels.
FIGSIZE = (8.0, 4.5)
DPI = 100


def per_frame_rotation_error(run_dir: Path, version: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-frame rotation error of one run, averaged over its samples and their parts.

    Reads ``metrics/rotation_error@v<version>.jsonl`` (``"ok"`` records only) and groups the pooled
    series ``rot_err`` by the parallel series ``frame``.

    Args:
        run_dir: the run folder.
        version: rotation_error version.

    Returns:
        frames (F,) int frame indices t ≥ 1, mean (F,) and std (F,, population) in radians, over all
        (sample, part) pairs that have frame t; empty arrays when the run has no such records.
    """
    records = RunDir(Path(run_dir)).read_metric_records(f"rotation_error@v{version}")
    frames, errors = [], []
    for record, _digest in records.values():
        if record.status != "ok" or "rot_err" not in record.per_frame:
            continue
        err = np.asarray(record.per_frame["rot_err"], dtype=np.float64)
        frame = record.per_frame.get("frame")
        frames.append(np.asarray(frame, dtype=np.int64) if frame is not None else np.arange(1, len(err) + 1))
        errors.append(err)
    if not errors:
        empty = np.zeros(0)
        return empty.astype(np.int64), empty, empty
    all_frames, all_errors = np.concatenate(frames), np.concatenate(errors)
    unique = np.unique(all_frames)
    mean = np.array([all_errors[all_frames == t].mean() for t in unique])
    std = np.array([all_errors[all_frames == t].std() for t in unique])
    return unique, mean, std


def plot_rotation_error_per_frame(
    run_dirs: Iterable[Path | str],
    path: Path | str,
    metric_versions: Mapping[str, int] | None = None,
    also: Sequence[str] = (),
) -> Path:
    """Line plot of rotation error (degrees) against frame index, one line per run, ±1 std band.

    Args:
        run_dirs: run folders, or folders holding them.
        path: the ``.png`` (or ``.pdf``) to write (atomically).
        metric_versions: pinned metric versions (the same rule as the table: one version per plot).
        also: further formats (``("pdf",)``) written beside ``path`` from the same drawing.

    Returns:
        ``path``.
    """
    from matplotlib import style
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    runs = sorted((load_run_scores(p) for p in find_run_dirs(run_dirs)), key=lambda r: r.sort_key)
    version = choose_versions(runs, ["rotation_error"], metric_versions).get("rotation_error", 1)
    with style.context("default"):
        figure = Figure(figsize=FIGSIZE, dpi=DPI)
        FigureCanvasAgg(figure)
        axes = figure.add_subplot()
        drawn = 0
        for run in runs:
            frames, mean, std = per_frame_rotation_error(run.path, version)
            if frames.size == 0:
                continue
            mean_deg, _ = to_display(mean, "rad")  # type: ignore[arg-type]
            std_deg, _ = to_display(std, "rad")  # type: ignore[arg-type]
            info = run.run
            gt_mark = "†" if info.get("uses_ground_truth") else ""  # the tables' "uses 3D ground truth" mark
            label = f"{info['method']}{gt_mark} / {info['ablation']} ({info['dataset']}, {info['run_id']})"
            color = f"C{drawn % 10}"
            axes.plot(frames, mean_deg, color=color, label=label, linewidth=1.5)
            band = (np.maximum(mean_deg - std_deg, 0.0), mean_deg + std_deg)  # errors are non-negative
            axes.fill_between(frames, *band, color=color, alpha=0.2, linewidth=0)
            drawn += 1
        if drawn:
            axes.legend(loc="upper left", fontsize="small")
        else:
            axes.text(0.5, 0.5, "no per-frame rotation errors in these runs", ha="center", va="center",
                      transform=axes.transAxes)
        axes.set_xlabel("frame")
        axes.xaxis.set_major_locator(MaxNLocator(integer=True))
        axes.set_ylabel("rotation error (deg)")
        axes.set_title(f"rotation_error v{version} per frame: mean ± 1 std over samples and parts")
        axes.grid(True, alpha=0.3)
        figure.tight_layout()
        for fmt in also:
            save_figure(figure, Path(path).with_suffix(f".{fmt}"))
        return save_figure(figure, path)
