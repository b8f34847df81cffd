"""Report figures beside the per-frame rotation plot: contact timelines, ablation bars, penetration depths.

Every figure is drawn with matplotlib's default style (a user's ``matplotlibrc`` cannot change it), at a
fixed size and dpi, and saved without time stamps or software names (:func:`save_figure`), so the same
inputs give the same bytes: tests check size, a few pixel statistics and byte equality. PNG or PDF is
chosen by the file suffix.

Data: the per-frame series the metric records keep (``contact`` 0/1 per frame, ``max_depth`` per frame
of ``penetration``) and the ablation :class:`~arthoi_bench.reports.tables.Table` (display units). The
ground-truth contact frames are not in the records; callers pass them from the dataset samples.
"""

from __future__ import annotations

import io
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from arthoi_bench.api.errors import UserError
from arthoi_bench.fileio import atomic_write_bytes
from arthoi_bench.reports.articulation import RunScores
from arthoi_bench.reports.tables import Table
from arthoi_bench.store import RunDir
from arthoi_bench.units import to_display

#: Width in inches and resolution of every figure (800 pixels wide).
WIDTH_IN = 8.0
DPI = 100
FIGURE_FORMATS = ("png", "pdf")
#: At most this many samples get a contact-timeline panel (the rest are named in the title).
MAX_TIMELINE_SAMPLES = 8


def save_figure(figure: Any, path: Path | str) -> Path:
    """Save ``figure`` deterministically as PNG or PDF (by suffix), atomically.

    Raises:
        UserError: a suffix other than ``.png`` / ``.pdf``.
    """
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in FIGURE_FORMATS:
        raise UserError(f"{path}: figures are written as {', '.join(FIGURE_FORMATS)}, not '{fmt}'")
    no_stamps = {"Creator": None, "Producer": None, "CreationDate": None}
    metadata = {"Software": None} if fmt == "png" else no_stamps
    buffer = io.BytesIO()
    figure.savefig(buffer, format=fmt, dpi=DPI, metadata=metadata)
    atomic_write_bytes(path, buffer.getvalue())
    return path


def _draw(path: Path | str, height_in: float, draw: Callable[[Any], None], also: Sequence[str] = ()) -> Path:
    """Draw a :data:`WIDTH_IN` × ``height_in`` figure with ``draw(figure)`` in the default style, save it.

    ``also``: further formats (e.g. ``("pdf",)``) saved beside ``path`` with that suffix, from the same
    drawing.
    """
    from matplotlib import style
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    with style.context("default"):
        figure = Figure(figsize=(WIDTH_IN, height_in), dpi=DPI)
        FigureCanvasAgg(figure)
        draw(figure)
        figure.tight_layout()
        for fmt in also:
            save_figure(figure, Path(path).with_suffix(f".{fmt}"))
        return save_figure(figure, path)


def run_label(run: RunScores) -> str:
    """Legend text of a run: ``method† / ablation (dataset)`` († when it reads ground truth)."""
    info = run.run
    mark = "†" if info.get("uses_ground_truth") else ""
    return f"{info['method']}{mark} / {info['ablation']} ({info['dataset']})"


def _records(run: RunScores, key: str) -> dict[str, Any]:
    """The run's ``"ok"`` records of one metric key (``name@vN``), for its own samples only."""
    samples = run.run.get("samples")
    wanted = set(samples) if isinstance(samples, list) else None
    records = RunDir(run.path).read_metric_records(key)
    return {
        s: rec for s, (rec, _) in sorted(records.items())
        if rec.status == "ok" and (wanted is None or s in wanted)
    }  # fmt: skip


# ------------------------------------------------------------------------------------ contact timeline
def contact_series(run: RunScores, version: int) -> dict[str, np.ndarray]:
    """Per-frame wrist contact of a run's samples: sample id → (T,) bool, from ``contact@v<version>``."""
    return {
        s: np.asarray(rec.per_frame["contact"], dtype=float) > 0.5
        for s, rec in _records(run, f"contact@v{version}").items()
        if "contact" in rec.per_frame
    }


def _intervals(flags: np.ndarray) -> list[tuple[int, int]]:
    """(start, length) of each run of True frames."""
    padded = np.concatenate([[False], np.asarray(flags, bool), [False]])
    edges = np.flatnonzero(padded[1:] != padded[:-1])
    return [(int(a), int(b - a)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def plot_contact_timelines(
    runs: Sequence[RunScores],
    path: Path | str,
    version: int = 1,
    gt_contact: Mapping[str, np.ndarray | None] | None = None,
    also: Sequence[str] = (),
) -> Path:
    """Contact timelines: per sample, the ground-truth contact frames and each run's, as bars over frames.

    Args:
        runs: runs with ``contact`` records (others add no track).
        path: ``.png`` or ``.pdf`` to write.
        version: the contact metric version.
        gt_contact: sample id → (T,) bool GT contact frames, or None where the sample has none.
        also: further formats written beside ``path`` (e.g. ``("pdf",)``).

    Returns:
        ``path``.
    """
    series = [(run_label(run), contact_series(run, version)) for run in runs]
    samples = sorted({s for _, by_sample in series for s in by_sample})
    shown, hidden = samples[:MAX_TIMELINE_SAMPLES], samples[MAX_TIMELINE_SAMPLES:]
    gt_contact = gt_contact or {}
    tracks: list[tuple[str, str, np.ndarray | None, str]] = []  # (sample, label, flags, colour)
    for sample in shown:
        tracks.append((sample, "ground truth", gt_contact.get(sample), "black"))
        for k, (label, by_sample) in enumerate(series):
            if sample in by_sample:
                tracks.append((sample, label, by_sample[sample], f"C{k % 10}"))
    height = float(np.clip(1.2 + 0.28 * len(tracks), 2.5, 12.0))

    def draw(figure: Any) -> None:
        axes = figure.add_subplot()
        if not tracks:
            axes.text(0.5, 0.5, "no per-frame contact records in these runs", ha="center", va="center",
                      transform=axes.transAxes)  # fmt: skip
            axes.set_axis_off()
            return
        labels = []
        for y, (sample, label, flags, colour) in enumerate(tracks):
            labels.append(f"{sample}: {label}")
            if flags is None:
                axes.text(0.0, y, "  no ground-truth contact frames", va="center", fontsize="x-small")
                continue
            axes.broken_barh(_intervals(flags), (y - 0.35, 0.7), facecolors=colour)
            axes.plot([0, len(flags)], [y, y], color="0.85", linewidth=0.5, zorder=0)
        axes.set_yticks(range(len(tracks)), labels, fontsize="x-small")
        axes.set_ylim(len(tracks) - 0.5, -0.5)
        axes.set_xlabel("frame")
        more = f" ({len(hidden)} more samples not shown)" if hidden else ""
        axes.set_title(f"wrist contact per frame (contact v{version}): ground truth vs methods{more}",
                       fontsize="small")  # fmt: skip
        axes.grid(True, axis="x", alpha=0.3)

    return _draw(path, height, draw, also)


# ---------------------------------------------------------------------------------------- ablation bars
def plot_ablation_bars(table: Table, path: Path | str, also: Sequence[str] = ()) -> Path:
    """Bars of the ablation table's measured rows: one panel per column, ± std as error bars.

    Args:
        table: the ablation table (values already in display units).
        path: ``.png`` or ``.pdf`` to write.
        also: further formats written beside ``path``.

    Returns:
        ``path``.
    """
    rows = [row for row in table.rows if row.measured]
    columns = [c for c in table.columns if any(r.cell(c.key).value is not None for r in rows)]

    def draw(figure: Any) -> None:
        if not columns:
            axes = figure.add_subplot()
            axes.text(0.5, 0.5, "no measured ablation values", ha="center", va="center",
                      transform=axes.transAxes)  # fmt: skip
            axes.set_axis_off()
            return
        n_cols = min(3, len(columns))
        n_rows = -(-len(columns) // n_cols)
        one_dataset = len({r.labels[2] for r in rows}) == 1
        names = [r.labels[1] if one_dataset else f"{r.labels[1]}\n{r.labels[2]}" for r in rows]
        for k, column in enumerate(columns):
            axes = figure.add_subplot(n_rows, n_cols, k + 1)
            values = [r.cell(column.key).value for r in rows]
            stds = [r.cell(column.key).std or 0.0 for r in rows]
            heights = [0.0 if v is None else v for v in values]
            colours = [f"C{i % 10}" for i in range(len(rows))]
            axes.bar(range(len(rows)), heights, yerr=stds, color=colours, capsize=3)
            for i, value in enumerate(values):
                if value is None:
                    axes.text(i, 0.0, "n/a", ha="center", va="bottom", fontsize="x-small")
            arrow = {"up": " ↑", "down": " ↓"}.get(column.direction or "", "")
            unit = f" ({column.unit})" if column.unit else ""
            axes.set_title(f"{column.name}{unit}{arrow}", fontsize="small")
            axes.set_xticks(range(len(rows)), names, fontsize="x-small", rotation=30, ha="right")
            axes.tick_params(axis="y", labelsize="x-small")
            axes.grid(True, axis="y", alpha=0.3)

    n_panels = max(1, len(columns))
    return _draw(path, 2.6 * -(-n_panels // 3) + 0.6, draw, also)


# ------------------------------------------------------------------------------- penetration histogram
def penetration_depths(run: RunScores, version: int) -> tuple[np.ndarray, int]:
    """Per-frame deepest penetration of a run's human into the object, over its samples' frames.

    Returns:
        (depths (N,) in metres of the frames with penetration, the total number of frames scored).
    """
    depths, n_frames = [], 0
    for rec in _records(run, f"penetration@v{version}").values():
        if "max_depth" not in rec.per_frame:
            continue
        series = np.asarray(rec.per_frame["max_depth"], dtype=np.float64)
        n_frames += series.size
        depths.append(series[series > 0.0])
    return (np.concatenate(depths) if depths else np.zeros(0)), n_frames


def plot_penetration_histogram(
    runs: Sequence[RunScores], path: Path | str, version: int = 1, also: Sequence[str] = ()
) -> Path:
    """Histogram of the per-frame deepest penetration (cm), one step line per run, shared bins.

    Args:
        runs: runs with ``penetration`` records (others are left out).
        path: ``.png`` or ``.pdf`` to write.
        version: the penetration metric version.
        also: further formats written beside ``path``.

    Returns:
        ``path``.
    """
    data = []
    for run in runs:
        depths, n_frames = penetration_depths(run, version)
        if n_frames:
            data.append((run_label(run), to_display(depths, "m")[0], n_frames))  # type: ignore[arg-type]

    def draw(figure: Any) -> None:
        axes = figure.add_subplot()
        positive = [d for _, d, _ in data if d.size]
        if not positive:
            text = "no penetration in these runs" if data else "no penetration records in these runs"
            axes.text(0.5, 0.5, text, ha="center", va="center", transform=axes.transAxes)
        else:
            top = max(float(d.max()) for d in positive)
            bins = np.linspace(0.0, top * 1.0001 if top > 0 else 1.0, 21)
            for k, (label, depths, n_frames) in enumerate(data):
                axes.hist(depths, bins=bins, histtype="step", linewidth=1.5, color=f"C{k % 10}",
                          label=f"{label}: {depths.size} of {n_frames} frames")  # fmt: skip
            axes.legend(loc="upper right", fontsize="x-small")
        axes.set_xlabel("deepest human vertex inside the object, per frame (cm)")
        axes.set_ylabel("frames")
        axes.set_title(f"penetration depth (penetration v{version}), frames with penetration only",
                       fontsize="small")  # fmt: skip
        axes.grid(True, alpha=0.3)

    return _draw(path, 4.5, draw, also)
