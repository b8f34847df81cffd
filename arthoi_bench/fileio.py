"""Atomic file writes (temp file in the same folder + fsync + rename) and safe reads."""

from __future__ import annotations

import io
import json
import os
import pickle
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from arthoi_bench.api.errors import ValidationError


def publish_file(tmp: str | os.PathLike[str], path: str | os.PathLike[str]) -> None:
    """Rename a finished temporary file over ``path``, with the permissions a plain ``open`` would give.

    ``tempfile.mkstemp`` creates files readable by their owner only (0600); results, tables and
    meshes are meant to be shared, so the file gets ``0666`` minus the process's umask (0644 usually)
    before the rename.
    """
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    os.replace(tmp, path)


def atomic_write_with(path: Path, write: Callable[[Path], object]) -> None:
    """Let ``write`` fill a temporary file beside ``path``, then fsync it and rename it over ``path``.

    Readers see the old file or the whole new one, never a part. The temporary file keeps ``path``'s
    suffix (writers such as PyAV pick the format from it).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=f".tmp{path.suffix}")
    os.close(fd)
    try:
        write(Path(tmp))
        with open(tmp, "rb") as handle:
            os.fsync(handle.fileno())
        publish_file(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that readers see the old file or the whole new one, never a part."""
    atomic_write_with(path, lambda tmp: tmp.write_bytes(data))


def atomic_write_text(path: Path, text: str) -> None:
    """Atomic UTF-8 text write."""
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: Path, obj: Any) -> None:
    """Atomic JSON write (indented, keys in insertion order, NaN refused)."""
    atomic_write_text(path, json.dumps(obj, indent=2, allow_nan=False) + "\n")


def atomic_save_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Atomic compressed ``.npz`` write."""
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    atomic_write_bytes(path, buffer.getvalue())


def read_json(path: Path) -> Any:
    """Read a JSON file; a missing or corrupt file raises :class:`ValidationError` naming it."""
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValidationError(f"{path}: file is missing") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValidationError(f"{path}: not valid JSON ({exc})") from None


def load_npz(path: Path) -> dict[str, np.ndarray]:
    """Read every array of an ``.npz`` without pickles; corrupt or truncated files raise ValidationError."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            return {key: data[key] for key in data.files}
    except FileNotFoundError:
        raise ValidationError(f"{path}: file is missing") from None
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
        raise ValidationError(f"{path}: corrupt or truncated npz ({exc})") from None


#: The globals a restricted unpickler may resolve: builtin containers and scalars, and what numpy needs to
#: rebuild arrays, dtypes and scalars (``numpy.core`` before numpy 2, ``numpy._core`` after). Anything
#: else — ``os.system``, ``builtins.eval``, a class of some package — is refused before it is called.
SAFE_PICKLE_GLOBALS: frozenset[tuple[str, str]] = frozenset(
    {("builtins", name) for name in ("dict", "list", "tuple", "set", "frozenset", "str", "bytes",
                                     "bytearray", "int", "float", "complex", "bool", "slice", "range")}
    | {("collections", "OrderedDict"), ("_codecs", "encode"), ("numpy", "ndarray"), ("numpy", "dtype")}
    | {(f"numpy.{core}.{module}", name) for core in ("core", "_core")
       for module, name in (("multiarray", "_reconstruct"), ("multiarray", "scalar"),
                            ("numeric", "_frombuffer"))}
)  # fmt: skip


class RestrictedUnpickler(pickle.Unpickler):
    """An unpickler for untrusted files: only :data:`SAFE_PICKLE_GLOBALS` can be resolved.

    Pickles run code by naming a callable (``find_class``) and calling it; refusing every name outside
    the allow-list keeps a pickle to plain containers, numbers, strings and numpy arrays.
    """

    def find_class(self, module: str, name: str) -> Any:
        """Resolve an allowed global; raise :class:`pickle.UnpicklingError` for any other."""
        if (module, name) not in SAFE_PICKLE_GLOBALS:
            raise pickle.UnpicklingError(
                f"refused global '{module}.{name}' (only builtin containers and numpy arrays are allowed)"
            )
        return super().find_class(module, name)


def _unpickle_restricted(handle: io.BufferedIOBase, path: Path) -> Any:
    try:
        return RestrictedUnpickler(handle, encoding="latin1").load()
    except pickle.UnpicklingError as exc:
        raise ValidationError(f"{path}: unsafe or corrupt pickle ({exc})") from None
    except (EOFError, ValueError, TypeError, AttributeError, ImportError, IndexError, KeyError) as exc:
        raise ValidationError(f"{path}: corrupt pickle ({type(exc).__name__}: {exc})") from None


def load_pickle_restricted(path: Path) -> Any:
    """Read an untrusted pickle with :class:`RestrictedUnpickler`.

    Raises:
        ValidationError: missing file, a global outside :data:`SAFE_PICKLE_GLOBALS`, or a corrupt pickle;
            the message names the file.
    """
    path = Path(path)
    try:
        with open(path, "rb") as handle:
            return _unpickle_restricted(handle, path)
    except FileNotFoundError:
        raise ValidationError(f"{path}: file is missing") from None


def load_npy_restricted(path: Path) -> Any:
    """Read a ``.npy`` file; an object array (``np.save`` of a dict) is unpickled with the restricted rules.

    ``np.save`` writes object arrays as a pickle after the npy header; ``np.load(allow_pickle=True)`` would
    run whatever that pickle names. Here plain arrays load with ``allow_pickle=False`` and object arrays
    through :class:`RestrictedUnpickler`; a 0-d object array (a saved dict) is returned as its item.

    Raises:
        ValidationError: missing, truncated or unsafe file (naming it).
    """
    path = Path(path)
    try:
        with open(path, "rb") as handle:
            try:
                version = np.lib.format.read_magic(handle)
                read_header = {(1, 0): np.lib.format.read_array_header_1_0,
                               (2, 0): np.lib.format.read_array_header_2_0}.get(version)  # fmt: skip
                if read_header is None:
                    raise ValueError(f"unsupported npy version {version}")
                shape, _, dtype = read_header(handle)
            except ValueError as exc:
                raise ValidationError(f"{path}: not a readable .npy file ({exc})") from None
            if not dtype.hasobject:
                handle.seek(0)
                return np.load(handle, allow_pickle=False)
            array = _unpickle_restricted(handle, path)
    except FileNotFoundError:
        raise ValidationError(f"{path}: file is missing") from None
    if isinstance(array, np.ndarray) and array.shape == () and shape == ():
        return array.item()
    return array
