"""Exceptions. Everything a user can cause derives from :class:`UserError` (CLI exit code 2)."""

from __future__ import annotations


class ArthoiError(Exception):
    """Base class of the toolkit's errors."""


class UserError(ArthoiError):
    """Bad input, an unknown name or a conflicting request: reported in one line, exit code 2."""


class ValidationError(UserError):
    """An array or file does not satisfy its contract (shape, dtype, finiteness, frame count)."""


class DatasetError(UserError):
    """A dataset folder is missing, incomplete or corrupt."""


class DatasetMissingError(DatasetError):
    """A dataset (or set of a synthetic dataset) is not on disk at all (a generator may create it)."""


class RegistryError(UserError):
    """An unknown or broken plugin name."""


class BodyModelError(UserError):
    """A body model cannot be built: its optional package or the user's model files are missing."""


class StoreError(UserError):
    """A run folder conflicts with the request (another config) or is corrupt."""
