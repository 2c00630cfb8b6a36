"""Reading input files: one place for the one-line errors of a missing or unreadable file.

Only regular files are read.  A directory, a named pipe (FIFO), a device or a
socket is refused before anything is read from it: reading a FIFO would wait
for a writer forever, and a device such as ``/dev/zero`` never ends.  The file
is opened without blocking and checked again on the open descriptor, so a path
swapped for a pipe between the two checks is refused too.
"""
from __future__ import annotations

import os
import stat
from pathlib import Path

from cre_nlp.errors import InputError

#: what a path is when it is not a regular file, for the messages
_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a named pipe (FIFO)"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISSOCK, "a socket"))


def _not_regular(name, path, mode):
    """The one-line InputError of a path that exists but is not a regular file."""
    kind = next((text for test, text in _KINDS if test(mode)), "not a regular file")
    if kind == "a directory":
        return InputError(f"{name}: is a directory, not a file ({path})")
    return InputError(f"{name}: is {kind}, not a regular file ({path}); give the path of a file")


def _shown(text):
    """``text`` as it appears in a one-line message: quoted if it holds a newline or another
    unprintable character."""
    text = str(text)
    return text if text.isprintable() else repr(text)


def read_bytes(path, limit=None):
    """(bytes, name): the file's content (its first ``limit`` bytes) and the file
    name used in messages; a missing, unreadable or non-regular file (directory,
    FIFO, device, socket) is a one-line InputError."""
    p = Path(path)
    name = _shown(p.name or str(path))
    path = _shown(path)
    try:
        mode = os.stat(p).st_mode
        if not stat.S_ISREG(mode):
            raise _not_regular(name, path, mode)
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
        with open(fd, "rb", closefd=True) as fh:
            mode = os.fstat(fh.fileno()).st_mode
            if not stat.S_ISREG(mode):
                raise _not_regular(name, path, mode)
            raw = fh.read() if limit is None else fh.read(limit)
    except InputError:
        raise
    except FileNotFoundError:
        raise InputError(f"{name}: file not found (looked for {path})") from None
    except IsADirectoryError:
        raise InputError(f"{name}: is a directory, not a file ({path})") from None
    except (OSError, ValueError) as exc:  # ValueError: a path with a NUL byte
        raise InputError(f"{name}: cannot read the file: {getattr(exc, 'strerror', None) or exc}") from None
    return raw, name
