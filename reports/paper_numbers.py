r"""Numbers the ArtHOI paper reports, as data, so report tables can print them beside measured rows.

Source: ``paper/arthoi-paper.tex`` (shared with the design docs). Values are copied as printed, in the
paper's display units, and are *never* re-measured here: tables label them "reported in paper (…)"
and keep them out of the bold "best value" comparison.

Adding a table: write one :class:`PaperTable` (its ``\label`` and number in the .tex, the evaluation
setting, the display unit of each column key, the rows in the paper's order) and add it to
:data:`PAPER_TABLES`. Column keys are shared with the report builder of that table (e.g. ``rot_mean``
in :mod:`arthoi_bench.reports.articulation`), which is how a paper value lands in the right column.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from arthoi_bench.api.errors import UserError

PAPER = "ArtHOI (paper/arthoi-paper.tex)"


@dataclass(frozen=True)
class PaperRow:
    """One method's row of a paper table.

    Attributes:
        method: the method's name as we print it (the paper's "Ours" is ``"ArtHOI"``).
        values: column key → value as printed, in :attr:`PaperTable.units`.
    """

    method: str
    values: Mapping[str, float]


@dataclass(frozen=True)
class PaperTable:
    r"""A table of the paper.

    Attributes:
        key: our name for it (``"articulation"``).
        tex_label: its ``\label`` in the .tex.
        number: its number in order of appearance in the .tex (IEEEtran prints it in Roman numerals).
        caption: its caption, shortened.
        setting: the data it was measured on, as shown in row labels.
        units: column key → display unit of the printed values.
        rows: the rows in the paper's order.
    """

    key: str
    tex_label: str
    number: int
    caption: str
    setting: str
    units: Mapping[str, str]
    rows: tuple[PaperRow, ...]

    @property
    def source(self) -> str:
        """Row label for its numbers, e.g. ``"reported in paper (ArtGS renders)"``."""
        return f"reported in paper ({self.setting})"

    @property
    def citation(self) -> str:
        """Where the numbers come from, for table notes."""
        return f"{PAPER}, Table {self.number} ({self.tex_label})"


#: Table 3 of the .tex ("Articulated object dynamics metrics under monocular setting"): rotation errors
#: in degrees on single-view renders of ArtGS scenes (§4.1 "Datasets and Metrics").
ARTICULATION = PaperTable(
    key="articulation",
    tex_label="tab:articulation_metrics",
    number=3,
    caption="Articulated object dynamics metrics under monocular setting (without multi-view input)",
    setting="ArtGS renders",
    units={"rot_mean": "deg", "rot_max": "deg", "rot_min": "deg"},
    rows=(
        PaperRow("D3D-HOI", {"rot_mean": 25.13, "rot_max": 57.29, "rot_min": 8.21}),
        PaperRow("3DADN", {"rot_mean": 21.17, "rot_max": 55.21, "rot_min": 5.62}),
        PaperRow("ArtHOI", {"rot_mean": 6.71, "rot_max": 21.41, "rot_min": 0.58}),
    ),
)

#: Table 6 of the .tex ("Ablation study results"): interaction metrics of the human and rotation errors
#: of the object, each ablation removing one component. The paper does not state its foot-sliding unit.
ABLATION = PaperTable(
    key="ablation",
    tex_label="tab:ablation",
    number=6,
    caption="Ablation study results",
    setting="the paper's generated videos",
    units={"xclip": "score", "foot_sliding": "as printed (unit not stated)", "contact": "%",
           "rot_mean": "deg", "rot_max": "deg", "rot_min": "deg"},  # fmt: skip
    rows=(
        PaperRow("Joint Opt.", {"xclip": 0.187, "foot_sliding": 0.67, "contact": 61.45, "rot_mean": 12.34,
                                "rot_max": 35.89, "rot_min": 2.01}),  # fmt: skip
        PaperRow("w/o L_a", {"xclip": 0.223, "foot_sliding": 0.42, "contact": 68.75, "rot_mean": 15.67,
                             "rot_max": 42.18, "rot_min": 4.56}),  # fmt: skip
        PaperRow("w/o L_k", {"xclip": 0.201, "foot_sliding": 0.58, "contact": 59.82, "rot_mean": 6.71,
                             "rot_max": 21.41, "rot_min": 0.58}),  # fmt: skip
        PaperRow("w/o L_s", {"xclip": 0.218, "foot_sliding": 0.49, "contact": 65.43, "rot_mean": 8.23,
                             "rot_max": 25.45, "rot_min": 0.79}),  # fmt: skip
        PaperRow("Full Model", {"xclip": 0.244, "foot_sliding": 0.31, "contact": 75.64, "rot_mean": 6.71,
                                "rot_max": 21.41, "rot_min": 0.58}),  # fmt: skip
    ),
)

#: Every transcribed table by key.
PAPER_TABLES: dict[str, PaperTable] = {ARTICULATION.key: ARTICULATION, ABLATION.key: ABLATION}


def paper_table(key: str) -> PaperTable:
    """The paper table named ``key``; an unknown key raises :class:`UserError` listing the known ones."""
    try:
        return PAPER_TABLES[key]
    except KeyError:
        raise UserError(f"no paper numbers for table '{key}'; known: {sorted(PAPER_TABLES)}") from None
