"""Reading input files: one place for the one-line errors of a missing or unreadable file."""
from __future__ import annotations

from pathlib import Path

from .errors import InputError


def read_bytes(path, limit=None):
    """(bytes, name): the file's content (its first ``limit`` bytes) and the file
    name used in messages; a missing or unreadable file is a one-line InputError."""
    p = Path(path)
    name = p.name or str(path)
    try:
        with open(p, "rb") as fh:
            raw = fh.read() if limit is None else fh.read(limit)
    except FileNotFoundError:
        raise InputError(f"{name}: file not found (looked for {path})") from None
    except IsADirectoryError:
        raise InputError(f"{name}: is a directory, not a file ({path})") from None
    except OSError as exc:
        raise InputError(f"{name}: cannot read the file: {exc.strerror or exc}") from None
    return raw, name
