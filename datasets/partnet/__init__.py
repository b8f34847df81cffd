"""``partnet``: PartNet-Mobility objects (``mobility.urdf``) as monocular videos rendered from their meshes.

Light to import (the registry imports it to list datasets); yourdfpy and the renderer load when the
dataset is opened. Data: ``<data root>/partnet/<id>/mobility.urdf`` (docs/datasets.md); nothing is generated.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from arthoi_bench.api import DatasetSpec

NAME = "partnet"


def _open(root: Path, seed: int) -> Any:
    # ``seed`` is unused: a real dataset has one version; the rendering is seeded by each sample id.
    from arthoi_bench.datasets.partnet.loader import PartNetDataset

    return PartNetDataset(Path(root))


SPEC = DatasetSpec(
    name=NAME,
    description="PartNet-Mobility mobility.urdf objects under <data root>/partnet: rendered opening videos",
    version="1",
    open=_open,
)
