"""``synth-rigid``: seeded videos of an Anny human pushing or lifting a rigid object, with GT and a prior.

synth-hoi with a rigid object (a box or a chair pushed along the floor, a box lifted off a table) for the
rigid-object table; format and conventions in docs/datasets.md (synth-rigid). Light to import (the
registry imports it to list datasets): the generator and its heavy dependencies (torch, anny, trimesh,
embree) load only when a set is generated or a sample is read.
"""

from __future__ import annotations

from pathlib import Path

from arthoi_bench.api import DatasetSpec
from arthoi_bench.datasets.synth_artic import SyntheticSet
from arthoi_bench.datasets.synth_rigid.storage import FORMAT_VERSION, read_rigid_sample

NAME = "synth-rigid"


class SyntheticRigidSet(SyntheticSet):
    """A generated synth-rigid set on disk: ``<root>/synth-rigid/seed-<seed>/`` (format: docs/datasets.md)."""

    default_name = NAME
    read_sample_folder = staticmethod(read_rigid_sample)
    format_version = FORMAT_VERSION


def _open(root: Path, seed: int) -> SyntheticRigidSet:
    return SyntheticRigidSet(root, seed)


def _generate(root: Path, seed: int, show_progress: bool = True, force: bool = False) -> Path:
    from arthoi_bench.datasets.synth_rigid.generator import generate_set

    return generate_set(Path(root), seed, name=NAME, show_progress=show_progress, force=force)


def _is_current(root: Path, seed: int) -> bool:
    from arthoi_bench.datasets.synth_artic.storage import set_folder
    from arthoi_bench.datasets.synth_rigid.generator import is_complete

    return is_complete(set_folder(root, NAME, seed))


SPEC = DatasetSpec(
    name=NAME,
    description="An Anny human pushing a box or a chair, or lifting a box off a table; GT + pose prior",
    version=str(FORMAT_VERSION),
    open=_open,
    generate=_generate,
    default_seed=0,
    is_current=_is_current,
)
