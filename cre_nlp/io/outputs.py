"""Output files: checked before the work starts, then replaced whole or not at all.

``check_outputs`` runs before a model is solved: an output path that is also
an input file or another output, or whose folder is missing or read-only, is
a one-line ``InputError`` naming the option and the path.

``atomic_write`` writes a file next to its target under a temporary name
(``.NAME.XXXXXXXX.tmp``), flushes and syncs it to disk, then renames it onto
the target with ``os.replace`` (atomic within a file system).  A failed write
(full disk, unserialisable data, an interrupted run) removes the temporary
file and leaves the target as it was: there is never a partial output.
A target that exists and is no regular file (a device such as ``/dev/null``,
a named pipe, ``/dev/stdout``) is written in place, as ``open`` would: it
cannot be replaced, and a failed write, flush or close is the same one-line
``InputError``.
"""
from __future__ import annotations

import errno
import json
import os
import re
import secrets
import stat

from cre_nlp.errors import InputError

# The files that ``report.write.write_report`` writes into the report folder.
REPORT_FILES = ("report.md", "report.json", "report.html", "structure.png", "frequencies.png", "residuals.png",
                "noise_test.png", "mode_shapes.png", "mac.png")
REPORT_STAGE_FIGURE = re.compile(r"error_map_stage\d+\.png")


# --------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------
def _open_temporary(folder, name):
    """(fd, path) of a new file ``.NAME.XXXXXXXX.tmp`` in ``folder``, with the
    permissions of any new file (0o666 less the umask, applied by the system)."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
    for _ in range(100):
        tmp = os.path.join(folder, f".{name}.{secrets.token_hex(4)}.tmp")
        try:
            return os.open(tmp, flags, 0o666), tmp
        except FileExistsError:
            continue
    raise FileExistsError(errno.EEXIST, "no free temporary file name", folder)


def _keep_mode(target, tmp):
    """A replaced file keeps its permissions."""
    try:
        mode = stat.S_IMODE(os.stat(target).st_mode)
    except FileNotFoundError:
        return
    os.chmod(tmp, mode)


def _sync_folder(folder):
    """Make the rename durable; file systems that cannot sync a folder are left as they are."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def special_file(path):
    """True if ``path`` exists and is neither a regular file nor a folder (a device, a named
    pipe, a socket), after symbolic links: written in place, never replaced."""
    try:
        mode = os.stat(path).st_mode
    except (OSError, ValueError):
        return False
    return not (stat.S_ISREG(mode) or stat.S_ISDIR(mode))


def _write_in_place(path, write):
    with open(path, "wb") as fh:  # a failed write, flush or close raises here
        write(fh)
        fh.flush()


def atomic_write(path, write, what):
    """Write ``path`` through ``write(fh)`` (``fh`` a binary file), all or nothing; returns ``path``.

    ``what`` names the content in the error: ``PATH: cannot write WHAT: PROBLEM``
    (an ``InputError``).  A symbolic link is written through, as ``open`` would.
    On any failure the temporary file is removed and the target is untouched.
    A device or named pipe (``special_file``) is written in place.
    """
    if special_file(path):
        try:
            _write_in_place(path, write)
        except OSError as exc:
            raise InputError(f"{os.fspath(path)}: cannot write {what}: {exc.strerror or exc}") from None
        return path
    target = os.path.realpath(os.fspath(path))
    folder, name = os.path.split(target)
    tmp = None
    try:
        fd, tmp = _open_temporary(folder, name)
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        _keep_mode(target, tmp)
        os.replace(tmp, target)
        tmp = None
    except OSError as exc:
        raise InputError(f"{os.fspath(path)}: cannot write {what}: {exc.strerror or exc}") from None
    finally:
        if tmp is not None:
            try:
                os.remove(tmp)
            except OSError:
                pass
    _sync_folder(folder)
    return path


def atomic_write_text(path, text, what):
    """Write the string ``text`` (UTF-8) to ``path`` with ``atomic_write``."""
    data = text.encode("utf-8")
    return atomic_write(path, lambda fh: fh.write(data), what)


def atomic_write_json(path, data, what, indent=2, allow_nan=True):
    """Write ``data`` as JSON to ``path`` with ``atomic_write``; the data are
    serialised first, so that a value JSON cannot hold leaves no file at all."""
    try:
        text = json.dumps(data, indent=indent, allow_nan=allow_nan)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{os.fspath(path)}: cannot write {what}: {exc}") from None
    return atomic_write_text(path, text + "\n", what)


# --------------------------------------------------------------------------
# Checking before the work starts
# --------------------------------------------------------------------------
def same_file(a, b):
    """True if paths ``a`` and ``b`` name one file (same resolved path, or the same
    existing file through a hard link or a case-insensitive file system)."""
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def _folder_of(path):
    return os.path.dirname(os.fspath(path)) or "."


def check_output_file(option, path):
    """``path`` can be written as a file: not a folder, in an existing writable folder;
    or a device or named pipe (``special_file``) open for writing."""
    if special_file(path):
        if not os.access(path, os.W_OK):
            raise InputError(f"{option} {path}: is not writable")
        return
    target = os.path.realpath(path)
    if os.path.isdir(target):
        raise InputError(f"{option} {path}: is a folder; give a file path")
    folder, shown = os.path.dirname(target), _folder_of(path)
    if not os.path.exists(folder):
        raise InputError(f"{option} {path}: folder {shown} does not exist")
    if not os.path.isdir(folder):
        raise InputError(f"{option} {path}: {shown} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise InputError(f"{option} {path}: folder {shown} is not writable")


def check_report_folder(option, folder):
    """``folder`` is a writable folder, or can be created; none of the report's files is a folder."""
    target = os.path.realpath(folder)
    if os.path.exists(target) and not os.path.isdir(target):
        raise InputError(f"{option} {folder}: is a file, not a folder")
    existing = target
    while not os.path.exists(existing):
        existing = os.path.dirname(existing)
    if not os.path.isdir(existing):
        raise InputError(f"{option} {folder}: cannot create it: {existing} is not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        problem = "folder is not writable" if existing == target else f"cannot create it: {existing} is not writable"
        raise InputError(f"{option} {folder}: {problem}")
    for name in REPORT_FILES:
        if os.path.isdir(os.path.join(target, name)):
            raise InputError(f"{option} {folder}: {os.path.join(folder, name)} is a folder")


def _is_report_name(name):
    return name in REPORT_FILES or REPORT_STAGE_FIGURE.fullmatch(name) is not None


def report_file(folder, path):
    """The name of the report file in ``folder`` that ``path`` is, or None."""
    where, name = os.path.split(os.path.realpath(path))
    if where == os.path.realpath(folder) and _is_report_name(name):
        return name
    try:
        names = os.listdir(folder)
    except OSError:
        return None
    for name in names:  # a hard link to the same file under another name
        if _is_report_name(name) and same_file(path, os.path.join(folder, name)):
            return name
    return None


def _clashes(inputs, outputs, report):
    """The first output path that is an input or another output, as a message; or None."""
    for k, (option, path) in enumerate(outputs):
        for what, source in inputs:
            if same_file(path, source):
                return f"{option} {path}: is also {what}; choose another output path"
        for other, earlier in outputs[:k]:
            if same_file(path, earlier):
                return f"{option} {path}: is also the {other} output; choose another output path"
        if report is not None and report_file(report[1], path):
            return f"{option} {path}: is also written by {report[0]} {report[1]}; choose another output path"
    if report is not None:
        option, folder = report
        for what, source in inputs:
            name = report_file(folder, source)
            if name:
                return (f"{option} {folder}: would write {os.path.join(folder, name)}, which is {what}; "
                        f"choose another report folder")
    return None


def check_outputs(inputs, outputs, report=None):
    """Refuse, before any work, outputs that would overwrite an input or each other, or cannot be written.

    ``inputs``: ``[(what, path)]``, e.g. ``("the test file", "test.json")``;
    ``outputs``: ``[(option, path)]`` of output files, e.g. ``("--json", "out.json")``;
    ``report``: ``(option, folder)`` of a report folder, or None.
    Raises ``InputError`` with one line naming the option and the path.
    """
    problem = _clashes(list(inputs), list(outputs), report)
    if problem:
        raise InputError(problem)
    for option, path in outputs:
        check_output_file(option, path)
    if report is not None:
        check_report_folder(*report)
