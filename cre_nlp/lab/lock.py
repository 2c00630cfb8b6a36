"""The exclusive lock of a results folder (``OUT/.lock``), held while a study writes there."""
from __future__ import annotations

import errno
import json
import os
import socket
import time

try:
    import fcntl
except ImportError:  # not a POSIX system: the lock falls back to the owner's pid
    fcntl = None

from cre_nlp.errors import InputError
from cre_nlp.lab.rows import warn

HELD_LOCKS = set()  # descriptors of the locks this process holds (forked workers close them)


def _alive(pid):
    if not isinstance(pid, int) or isinstance(pid, bool) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class OutputLock:
    """The exclusive lock of a results folder, held while a study writes there.

    ``OUT/.lock`` names its owner (pid, host) and is ``flock``-ed; the kernel
    drops a flock when its process dies, even by ``kill -9``, so a lock file
    whose flock can be taken was left by a dead study: it is taken over, with a
    one-line warning.  A second study on the folder is an InputError at once.
    (Where flock is not available the owner's pid decides: alive on this host
    means taken.)"""

    def __init__(self, out_dir, stream=None):
        self.out_dir, self.path, self.stream, self.fd = out_dir, os.path.join(out_dir, ".lock"), stream, None

    def __enter__(self):
        while True:  # again if the file was removed or replaced between open and flock
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
            try:
                self._take(fd)
                current = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                current = False
            except BaseException:
                os.close(fd)
                raise
            if current:
                break
            os.close(fd)
        previous = _lock_owner(fd)
        if previous:
            warn(self.stream, f"{self.path}: left by a study ({_who(previous)}) that is no longer running; "
                               f"taken over")
        me = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.strftime("%Y-%m-%dT%H:%M:%S")}
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(me) + "\n").encode("utf-8"), 0)
        self.fd = fd
        HELD_LOCKS.add(fd)
        return self

    def __exit__(self, *exc):
        fd, self.fd = self.fd, None
        HELD_LOCKS.discard(fd)
        try:
            if os.path.samestat(os.fstat(fd), os.stat(self.path)):
                os.unlink(self.path)  # while still flock-ed: an opener waiting on this file sees it is gone
        except FileNotFoundError:
            pass
        finally:
            os.close(fd)

    def _take(self, fd):
        """flock ``fd``, or InputError naming the study that holds the folder."""
        if fcntl is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                return
            except BlockingIOError:
                self._refuse(_lock_owner(fd))
            except OSError as exc:
                if exc.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL):
                    raise
        owner = _lock_owner(fd)  # no flock on this file system: the owner's pid decides
        if owner and owner.get("host") == socket.gethostname() and _alive(owner.get("pid")):
            self._refuse(owner)

    def _refuse(self, owner):
        raise InputError(f"{self.out_dir}: another study ({_who(owner)}) is writing here; "
                         f"wait for it or choose another --out")


def _lock_owner(fd):
    """The owner a lock file names: a dict, None for an empty file."""
    try:
        owner = json.loads(os.pread(fd, 4096, 0).decode("utf-8") or "null")
    except (ValueError, OSError):
        return {"pid": "unknown"}
    return owner if isinstance(owner, dict) or owner is None else {"pid": "unknown"}


def _who(owner):
    owner = owner or {}
    pid, host = owner.get("pid", "unknown"), owner.get("host")
    return f"pid {pid}" + (f" on {host}" if host and host != socket.gethostname() else "")

