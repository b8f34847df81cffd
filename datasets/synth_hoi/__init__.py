"""``synth-hoi``: seeded videos of an Anny human opening articulated objects, with GT and a pose prior.

Light to import (the registry imports it to list datasets): the generator and its heavy dependencies
(torch, anny, trimesh, embree, MuJoCo) load only when a set is generated or a sample is read.
"""

from __future__ import annotations

from pathlib import Path

from arthoi_bench.api import DatasetSpec
from arthoi_bench.datasets.synth_artic import SyntheticSet
from arthoi_bench.datasets.synth_hoi.storage import FORMAT_VERSION, read_hoi_sample

NAME = "synth-hoi"


class SyntheticHOISet(SyntheticSet):
    """A generated synth-hoi set on disk: ``<root>/synth-hoi/seed-<seed>/`` (format: docs/datasets.md)."""

    default_name = NAME
    read_sample_folder = staticmethod(read_hoi_sample)
    format_version = FORMAT_VERSION


def _open(root: Path, seed: int) -> SyntheticHOISet:
    return SyntheticHOISet(root, seed)


def _generate(root: Path, seed: int, show_progress: bool = True, force: bool = False) -> Path:
    from arthoi_bench.datasets.synth_hoi.generator import generate_set

    return generate_set(Path(root), seed, name=NAME, show_progress=show_progress, force=force)


def _is_current(root: Path, seed: int) -> bool:
    from arthoi_bench.datasets.synth_artic.storage import set_folder
    from arthoi_bench.datasets.synth_hoi.generator import is_complete

    return is_complete(set_folder(root, NAME, seed))


SPEC = DatasetSpec(
    name=NAME,
    description="An Anny human opening doors, drawers, fridges, cabinets, microwaves; GT motion + pose prior",
    version=str(FORMAT_VERSION),
    open=_open,
    generate=_generate,
    default_seed=0,
    is_current=_is_current,
)
