"""The package's exception hierarchy.

Every error that library code raises on purpose derives from :class:`MaslamError`;
the command line turns these into one clear line and a non-zero exit code. Each
sub-package adds its own subclass (``SimError``, ``PlanningError``, ...) next to its
code; the root and the cross-cutting kinds live here, in the lowest layer.
"""

from __future__ import annotations


class MaslamError(Exception):
    """Root of every error that ma-slam raises deliberately."""


class ConfigError(MaslamError):
    """A configuration file or value is invalid (names the file and the field)."""


class InputError(MaslamError):
    """An input file or array is missing, malformed or out of range."""


class MapFileError(InputError):
    """A map file (PGM/PNG image or its map_server YAML) cannot be read or written."""


class SlamError(MaslamError):
    """Raised by the SLAM front-end, back-end, readers and writers."""
