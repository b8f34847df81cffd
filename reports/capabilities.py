"""The capability table (the paper's Table 1) from the methods the registry knows.

Each registered method's row comes from its :class:`~arthoi_bench.api.method.MethodSpec`: the declared
``capabilities`` (a subset of :data:`~arthoi_bench.api.method.CAPABILITIES`: HOI, RGB, Art, Phy, ZS) and
``uses_ground_truth`` (a † mark, as in every other table). Nothing is measured: a ✓ is what the plugin
declares. The paper's rows follow, labelled "reported in paper".
"""

from __future__ import annotations

from collections.abc import Sequence

from arthoi_bench import registry
from arthoi_bench.api.errors import RegistryError
from arthoi_bench.api.method import CAPABILITIES, MethodSpec
from arthoi_bench.reports.paper_numbers import CAPABILITIES as PAPER_CAPABILITIES
from arthoi_bench.reports.paper_numbers import PaperTable
from arthoi_bench.reports.tables import Cell, Column, Row, Table

#: Column keys of the capability names, in the paper's order (HOI, RGB, Art, Phy, ZS).
CAPABILITY_KEYS: dict[str, str] = {name: name.lower() for name in CAPABILITIES}
CAPABILITY_TEXT = {
    "HOI": "human-object interaction", "RGB": "RGB rendering", "Art": "articulated objects",
    "Phy": "physical constraints", "ZS": "zero-shot",
}  # fmt: skip
LABEL_NAMES = ("Method", "Kind", "Source")


def capability_row(spec: MethodSpec) -> Row:
    """One registry method's row: a ✓ for each declared capability, † when it reads ground truth."""
    cells = {key: Cell(float(name in spec.capabilities)) for name, key in CAPABILITY_KEYS.items()}
    markers = ("dag",) if spec.uses_ground_truth else ()
    return Row((spec.name, spec.kind, "registry (declared)"), cells, measured=True, source="registry",
               markers=markers)  # fmt: skip


def build_capability_table(
    specs: Sequence[MethodSpec] | None = None, paper: PaperTable | None = PAPER_CAPABILITIES
) -> Table:
    """The capability table of the registered methods, then the paper's Table 1.

    Args:
        specs: the methods to list; default every method the registry knows (sorted by name). A method
            that fails to load gets a row of "n/a" cells naming the error rather than stopping the table.
        paper: the paper table whose rows follow (None: registry rows only).

    Returns:
        The table: label columns Method, Kind, Source; check columns HOI, RGB, Art, Phy, ZS.
    """
    rows: list[Row] = []
    gt_fields: set[str] = set()
    if specs is None:
        for name in registry.names("methods"):
            try:
                spec = registry.get_method(name)
            except RegistryError as exc:
                cells = {key: Cell.na(f"{name}: {exc}") for key in CAPABILITY_KEYS.values()}
                rows.append(Row((name, "", "registry (failed to load)"), cells, measured=True,
                                source="registry"))  # fmt: skip
                continue
            gt_fields |= set(spec.uses_ground_truth)
            rows.append(capability_row(spec))
    else:
        for spec in sorted(specs, key=lambda s: s.name):
            gt_fields |= set(spec.uses_ground_truth)
            rows.append(capability_row(spec))
    if paper is not None:
        for paper_row in paper.rows:
            cells = {key: Cell(value) for key, value in paper_row.values.items()}
            rows.append(Row((paper_row.method, "", paper.source), cells, measured=False,
                            source="reported in paper", group=1))  # fmt: skip
    columns = tuple(Column(key, name, check=True) for name, key in CAPABILITY_KEYS.items())
    notes = ["Columns: " + "; ".join(f"{name}: {text}" for name, text in CAPABILITY_TEXT.items()) + "."]
    notes.append("Registry rows: capabilities each MethodSpec declares, not measured.")
    if paper is not None:
        notes.append(f"Paper rows: {paper.citation}; copied as printed.")
    markers = {"dag": f"uses 3D ground truth ({', '.join(sorted(gt_fields))})"} if gt_fields else {}
    return Table(
        title="Comparison of capabilities",
        label_names=LABEL_NAMES,
        columns=columns,
        rows=tuple(rows),
        markers=markers,
        notes=tuple(notes),
        latex_label="tab:capabilities",
    )
