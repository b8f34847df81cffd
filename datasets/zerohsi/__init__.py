"""``zerohsi``: ZeroHSI-style tasks (scene, object, prompt, initial human position and heading, length).

Light to import (the registry imports it to list datasets). Data: ``<data root>/zerohsi/manifest.json``
(format in docs/datasets.md); nothing is generated.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from arthoi_bench.api import DatasetSpec

NAME = "zerohsi"


def _open(root: Path, seed: int) -> Any:
    # ``seed`` is unused: the tasks are data; the renders are deterministic.
    from arthoi_bench.datasets.zerohsi.loader import ZeroHSIDataset

    return ZeroHSIDataset(Path(root))


SPEC = DatasetSpec(
    name=NAME,
    description="ZeroHSI-style tasks (<data root>/zerohsi/manifest.json): scene, object, prompt, start pose",
    version="1",
    open=_open,
)
