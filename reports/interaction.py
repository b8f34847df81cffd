"""The interaction-quality table (the paper's Table 2) and the rigid-object table (Table 4) from run folders.

Both read each run's ``scores.json`` (run values: means over samples) and, for the ``± std``, the
per-sample values in ``metrics/<metric>@v<N>.jsonl``; columns follow the paper's order. The Zero-shot
column of Table 2 is the ``ZS`` capability the method's :class:`~arthoi_bench.api.method.MethodSpec`
declares (looked up in the registry). SI values become display units in
:func:`arthoi_bench.units.to_display` only: foot sliding in cm, contact and penetration in %, smoothness
(std of joint speeds) in m/s.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path

from arthoi_bench import registry
from arthoi_bench.api.errors import RegistryError
from arthoi_bench.reports.articulation import MetricColumn, RunScores, _metric_column, build_metric_table
from arthoi_bench.reports.paper_numbers import INTERACTION, RIGID, PaperTable
from arthoi_bench.reports.tables import Cell, Column, Table

#: The interaction table's metric columns (after Zero-shot), in the paper's order; keys shared with its rows.
INTERACTION_COLUMNS: tuple[MetricColumn, ...] = (
    _metric_column("xclip", "X-CLIP", "xclip", "xclip", "score", "up", "{:.3f}", sample_std=True),
    _metric_column("smoothness", "Smoothness", "smoothness", "speed_std", "m/s", "down", sample_std=True),
    _metric_column("foot_sliding", "Foot sliding", "foot_sliding", "foot_sliding", "m", "down",
                   sample_std=True),
    _metric_column("contact", "Contact", "contact", "contact_ratio", "ratio", "up", sample_std=True),
    _metric_column("penetration", "Penetration", "penetration", "ratio", "ratio", "down", sample_std=True),
)  # fmt: skip

#: The rigid-object table's columns (the paper's Table 4).
RIGID_COLUMNS: tuple[MetricColumn, ...] = tuple(
    c for c in INTERACTION_COLUMNS if c.column.key in ("foot_sliding", "contact", "penetration")
)

#: The human-accuracy table's columns (ours; the paper has no such table): joint errors against the
#: sample's ground-truth motion, then contact % for comparison.
HUMAN_COLUMNS: tuple[MetricColumn, ...] = (
    _metric_column("mpjpe", "MPJPE", "human_joint_error", "mpjpe", "m", "down", sample_std=True),
    _metric_column("hand_jpe", "Hand JPE", "human_joint_error", "hand_jpe", "m", "down", sample_std=True),
    _metric_column("hand_jpe_contact", "Hand JPE (contact)", "human_joint_error", "hand_jpe_contact", "m",
                   "down", sample_std=True),
    _metric_column("root_error", "Root err.", "human_joint_error", "root_error", "m", "down",
                   sample_std=True),
    _metric_column("contact", "Contact", "contact", "contact_ratio", "ratio", "up", sample_std=True),
)  # fmt: skip

#: Metrics that make a run belong in the interaction (or rigid) table.
INTERACTION_METRICS: tuple[str, ...] = tuple(dict.fromkeys(c.metric for c in INTERACTION_COLUMNS))
#: The metric that makes a run belong in the human-accuracy table.
HUMAN_METRICS: tuple[str, ...] = ("human_joint_error",)

ZERO_SHOT = Column("zero_shot", "Zero-shot", check=True)

_UNIT_NOTE = (
    "The paper states no unit for smoothness and foot sliding: its values are printed as they stand "
    "(ours: m/s and cm)."
)
_STD_NOTE = "mean ± population std over the samples of a run (std shown with 2 or more scored samples)."


def zero_shot_cell(run: RunScores, capabilities: Mapping[str, frozenset[str]] | None = None) -> Cell:
    """✓ when the run's method declares the ``ZS`` capability, ✗ otherwise, n/a when it is not registered.

    Args:
        run: the run.
        capabilities: method name → declared capabilities (default: looked up in the registry).
    """
    method = str(run.run["method"])
    if capabilities is not None and method in capabilities:
        return Cell(float("ZS" in capabilities[method]))
    try:
        spec = registry.get_method(method)
    except RegistryError:
        return Cell.na(f"method '{method}' is not in the registry: capabilities unknown")
    return Cell(float("ZS" in spec.capabilities))


def build_interaction_table(
    run_dirs: Iterable[Path | str],
    metric_versions: Mapping[str, int] | None = None,
    paper: PaperTable | None = INTERACTION,
    capabilities: Mapping[str, frozenset[str]] | None = None,
    pool_seeds: bool = False,
) -> Table:
    """The interaction-quality table of the runs, then the paper's Table 2.

    Args:
        run_dirs: run folders or folders holding them (an empty list gives the paper's rows only).
        metric_versions: pinned metric versions when runs hold several.
        paper: the paper table whose rows follow (None: measured rows only).
        capabilities: method → declared capabilities, overriding the registry lookup (tests, adapters).
        pool_seeds: one row per set of runs that differ only in the method seed (mean ± std over seeds).

    Returns:
        Label columns Method, Ablation, Dataset, N; Zero-shot, X-CLIP, Smoothness, Foot sliding,
        Contact, Penetration.

    Raises:
        UserError: a column would mix metric versions.
    """
    notes = [_STD_NOTE, "Contact: wrists within 0.10 m of the object surface; penetration: share of "
             "human vertices inside the object, per frame."]  # fmt: skip
    if paper is not None:
        notes.append(_UNIT_NOTE)
    return build_metric_table(
        run_dirs, INTERACTION_COLUMNS, paper, "Interaction quality", "tab:interaction", notes,
        metric_versions, extra_columns=[(ZERO_SHOT, lambda run: zero_shot_cell(run, capabilities))],
        pool_seeds=pool_seeds,
    )  # fmt: skip


def build_rigid_table(
    run_dirs: Iterable[Path | str],
    metric_versions: Mapping[str, int] | None = None,
    paper: PaperTable | None = RIGID,
    pool_seeds: bool = False,
) -> Table:
    """The rigid-object table (foot sliding, contact, penetration) of the runs, then the paper's Table 4.

    Args:
        run_dirs: run folders on rigid-object data (an empty list gives the paper's rows only).
        metric_versions: pinned metric versions.
        paper: the paper table whose rows follow (None: measured rows only).
        pool_seeds: one row per set of runs that differ only in the method seed (mean ± std over seeds).

    Raises:
        UserError: a column would mix metric versions.
    """
    notes = [_STD_NOTE]
    if paper is not None:
        notes.append("The paper states no unit for foot sliding: its values are printed as they stand "
                     "(ours: cm).")
    return build_metric_table(
        run_dirs, RIGID_COLUMNS, paper, "Rigid objects (monocular RGB)", "tab:rigid", notes, metric_versions,
        pool_seeds=pool_seeds,
    )


def build_human_table(
    run_dirs: Iterable[Path | str], metric_versions: Mapping[str, int] | None = None, pool_seeds: bool = False
) -> Table:
    """The human-accuracy table: joint errors against the ground-truth motion, and contact %.

    Contact % rewards a hand near the reconstructed object wherever the true hand was (docs/metrics.md,
    ``human_joint_error``); this table puts the two side by side. The paper has no such table, so no
    paper rows follow.

    Args:
        run_dirs: run folders with ``human_joint_error`` scores (an empty list gives an empty table).
        metric_versions: pinned metric versions.
        pool_seeds: one row per set of runs that differ only in the method seed (mean ± std over seeds).

    Returns:
        Label columns Method, Ablation, Dataset, N; MPJPE, Hand JPE, Hand JPE (contact), Root err.,
        Contact.

    Raises:
        UserError: a column would mix metric versions.
    """
    notes = [_STD_NOTE, "Joint errors against the sample's ground-truth human motion, world frame, no "
             "alignment; Hand JPE: the wrists, (contact): over the ground-truth contact frames; contact as "
             "in the interaction table. Ours: the paper reports no such table."]  # fmt: skip
    return build_metric_table(
        run_dirs, HUMAN_COLUMNS, None, "Human accuracy against the ground truth", "tab:human", notes,
        metric_versions, pool_seeds=pool_seeds,
    )
