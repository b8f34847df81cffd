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

#: Table 1 of the .tex ("Comparison of capabilities across different approaches"): 1 = ✓, 0 = ✗, in the
#: paper's reading order (its two side-by-side halves row by row). Keys: the :data:`CAPABILITY_KEYS`.
CAPABILITIES = PaperTable(
    key="capabilities",
    tex_label="tab:method-comparison",
    number=1,
    caption="Comparison of capabilities across different approaches",
    setting="the paper's Table 1",
    units={"hoi": "check", "rgb": "check", "art": "check", "phy": "check", "zs": "check"},
    rows=tuple(
        PaperRow(method, dict(zip(("hoi", "rgb", "art", "phy", "zs"), map(float, marks), strict=True)))
        for method, marks in (
            ("CHOIS", (1, 0, 0, 1, 0)),
            ("Nifty", (1, 0, 0, 1, 0)),
            ("LINGO", (1, 0, 0, 1, 0)),
            ("TRUMANS", (1, 0, 0, 1, 0)),
            ("GenZi", (1, 0, 0, 0, 1)),
            ("ZeroHSI", (1, 0, 0, 0, 1)),
            ("InterDreamer", (1, 0, 0, 0, 1)),
            ("Chao et al.", (0, 0, 1, 1, 0)),
            ("Song et al.", (0, 0, 1, 1, 0)),
            ("ArtHOI", (1, 1, 1, 1, 1)),
        )
    ),
)

#: Table 2 of the .tex ("Comparison of interaction quality"), ZeroHSI's protocol on Replica scenes.
#: ``zero_shot`` is the paper's check column (1 = ✓). Contact and penetration are in percent; the paper
#: states no unit for smoothness and foot sliding.
INTERACTION = PaperTable(
    key="interaction",
    tex_label="tab:interaction_metrics",
    number=2,
    caption="Comparison of interaction quality",
    setting="ZeroHSI protocol",
    units={"zero_shot": "check", "xclip": "score", "smoothness": "as printed (unit not stated)",
           "foot_sliding": "as printed (unit not stated)", "contact": "%", "penetration": "%"},  # fmt: skip
    rows=(
        PaperRow("TRUMANS", {"zero_shot": 0.0, "xclip": 0.169, "smoothness": 0.84, "foot_sliding": 1.10,
                             "contact": 29.07, "penetration": 0.12}),  # fmt: skip
        PaperRow("LINGO", {"zero_shot": 0.0, "xclip": 0.205, "smoothness": 0.30, "foot_sliding": 0.43,
                           "contact": 30.12, "penetration": 0.36}),  # fmt: skip
        PaperRow("CHOIS", {"zero_shot": 0.0, "xclip": 0.111, "smoothness": 0.64, "foot_sliding": 1.17,
                           "contact": 39.72, "penetration": 0.09}),  # fmt: skip
        PaperRow("ZeroHSI", {"zero_shot": 1.0, "xclip": 0.204, "smoothness": 1.74, "foot_sliding": 0.44,
                             "contact": 61.95, "penetration": 1.49}),  # fmt: skip
        PaperRow("ArtHOI", {"zero_shot": 1.0, "xclip": 0.244, "smoothness": 0.87, "foot_sliding": 0.31,
                            "contact": 75.64, "penetration": 0.08}),  # fmt: skip
    ),
)

#: Table 4 of the .tex ("Rigid object comparison under monocular RGB").
RIGID = PaperTable(
    key="rigid",
    tex_label="tab:rigid_comparison",
    number=4,
    caption="Rigid object comparison under monocular RGB",
    setting="rigid objects, monocular RGB",
    units={"foot_sliding": "as printed (unit not stated)", "contact": "%", "penetration": "%"},
    rows=(
        PaperRow("SAM3D+FP", {"foot_sliding": 1.72, "contact": 26.41, "penetration": 0.10}),
        PaperRow("ZeroHSI", {"foot_sliding": 0.41, "contact": 70.32, "penetration": 1.52}),
        PaperRow("ArtHOI", {"foot_sliding": 0.28, "contact": 76.18, "penetration": 0.06}),
    ),
)

#: Table 5 of the .tex ("User study"): % of the 51 participants' answers preferring ArtHOI over each
#: baseline, per criterion.
USER_STUDY = PaperTable(
    key="user_study",
    tex_label="tab:user_study",
    number=5,
    caption="User study: percentage of participants who preferred ArtHOI over each baseline",
    setting="51 participants, 20 sequences",
    units={"realism": "%", "contact_quality": "%", "smoothness": "%", "overall": "%"},
    rows=(
        PaperRow("ArtHOI vs. TRUMANS", {"realism": 96.08, "contact_quality": 98.00, "smoothness": 92.16,
                                        "overall": 98.04}),  # fmt: skip
        PaperRow("ArtHOI vs. CHOIS", {"realism": 95.20, "contact_quality": 89.08, "smoothness": 94.83,
                                      "overall": 95.28}),  # fmt: skip
        PaperRow("ArtHOI vs. LINGO", {"realism": 90.20, "contact_quality": 87.13, "smoothness": 92.00,
                                      "overall": 91.51}),  # fmt: skip
        PaperRow("ArtHOI vs. ZeroHSI", {"realism": 91.18, "contact_quality": 85.41, "smoothness": 84.21,
                                        "overall": 89.42}),  # fmt: skip
    ),
)

#: Every transcribed table by key.
PAPER_TABLES: dict[str, PaperTable] = {
    table.key: table for table in (CAPABILITIES, INTERACTION, ARTICULATION, RIGID, USER_STUDY, ABLATION)
}


def paper_table(key: str) -> PaperTable:
    """The paper table named ``key``; an unknown key raises :class:`UserError` listing the known ones."""
    try:
        return PAPER_TABLES[key]
    except KeyError:
        raise UserError(f"no paper numbers for table '{key}'; known: {sorted(PAPER_TABLES)}") from None
