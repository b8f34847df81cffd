"""Atomic writes: whole files or none, the permissions of a plain open, nothing left behind."""

from __future__ import annotations

import os
import stat

import numpy as np
import pytest

from arthoi_bench.fileio import atomic_save_npz, atomic_write_json, load_npz, read_json


def test_atomic_writes_replace_whole_files_with_umask_permissions(tmp_path) -> None:
    old = os.umask(0o022)
    try:
        atomic_write_json(tmp_path / "a.json", {"x": 1})
        atomic_write_json(tmp_path / "a.json", {"x": 2})  # replaces
        atomic_save_npz(tmp_path / "b.npz", {"v": np.arange(3)})
    finally:
        os.umask(old)
    assert read_json(tmp_path / "a.json") == {"x": 2}
    np.testing.assert_array_equal(load_npz(tmp_path / "b.npz")["v"], np.arange(3))
    for name in ("a.json", "b.npz"):  # 0666 minus the umask, not mkstemp's owner-only 0600
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o644
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "b.npz"]  # no temporary files


def test_a_failed_write_leaves_the_old_file(tmp_path) -> None:
    atomic_write_json(tmp_path / "a.json", {"x": 1})
    with pytest.raises(ValueError):
        atomic_write_json(tmp_path / "a.json", {"x": float("nan")})  # NaN refused before writing
    assert read_json(tmp_path / "a.json") == {"x": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]
