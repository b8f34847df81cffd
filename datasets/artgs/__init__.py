"""``artgs``: real ArtGS scenes (two-state multi-view captures) as videos rendered from the GT meshes.

Light to import (the registry imports it to list datasets): the loader and the renderer load when the
dataset is opened. Data: ``<data root>/artgs/<scene>/`` (layout in docs/datasets.md); nothing is generated.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from arthoi_bench.api import DatasetSpec

NAME = "artgs"


def _open(root: Path, seed: int) -> Any:
    # ``seed`` is unused: a real dataset has one version; the rendering is seeded by each sample id.
    from arthoi_bench.datasets.artgs.loader import ArtGSDataset

    return ArtGSDataset(Path(root))


SPEC = DatasetSpec(
    name=NAME,
    description="ArtGS scenes (real layout under <data root>/artgs): videos rendered from the GT part meshes",
    version="1",
    open=_open,
)
