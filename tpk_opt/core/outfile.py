"""Writing the files tpk_opt produces (tables, reports, headers, figures, CSVs): one safe writer.

Every output file goes through :func:`write_file`, which

* writes only regular files: an existing device, FIFO, socket or directory at the path is
  refused (:class:`~tpk_opt.core.errors.OutputError`) and left untouched;
* follows a symlink: the regular file it points to is replaced and the link itself is kept
  (a symlink to nothing, or to anything but a regular file, is refused like that thing);
* writes a temporary file ``.NAME.XXXXXXXX.tmp`` beside the destination and renames it into
  place, so a reader sees the old file or the complete new one, never a part; the temporary
  file is removed on every failure (a full or read-only file system, an exception, SIGINT or
  SIGTERM turned into an exception); only SIGKILL or a power cut can leave one behind;
* gives the new file the permissions of a plain ``open`` (an existing file keeps its mode, a
  new one gets ``0o666`` less the umask); a hard link to the old file keeps the old content.

:func:`check_target` makes the same checks without writing, for callers that can check before
their expensive work.
"""
import os
import stat
import tempfile
from pathlib import Path

from tpk_opt.core.errors import OutputError

_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def _fail(name, path, text):
    return OutputError(f"{name} = {str(path)!r}: {text}")


def _not_regular(mode):
    """What a non-regular file is (text), or ``None`` for a regular file."""
    if stat.S_ISREG(mode):
        return None
    return next((kind for test, kind in _KINDS if test(mode)), "not a regular file")


def check_target(path, name="path"):
    """The file a write of ``path`` replaces or creates, checked (symlinks resolved).

    Parameters
    ----------
    path : str or Path
        The file to write.
    name : str
        The parameter or flag the path came from (messages read ``name = 'path': ...``).

    Returns
    -------
    pathlib.Path
        The destination: ``path`` with every symlink resolved.

    Raises
    ------
    OutputError
        An empty path; a directory, FIFO, device or socket at the path (or where its symlink
        points); a symlink to nothing; a parent that is missing, not a directory or not writable.
    """
    if not str(path).strip():
        raise OutputError(f"{name}: an empty file name")
    path = Path(path)
    dest = Path(os.path.realpath(path))
    try:
        mode = os.stat(dest).st_mode
    except FileNotFoundError:
        mode = None
    except OSError as exc:
        raise _fail(name, path, f"cannot inspect ({exc.strerror or exc})") from None
    if mode is not None:
        kind = _not_regular(mode)
        if kind is not None:
            raise _fail(name, path, f"{kind}, not a regular file: refused (only regular files are written)")
    elif os.path.islink(path):
        raise _fail(name, path, f"a symlink to a missing file ({os.readlink(path)!r}): refused")
    parent = dest.parent
    if not parent.is_dir():
        raise OutputError(f"{name}: directory {str(path.parent)!r} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"{name}: cannot write in directory {str(path.parent)!r} (permission denied)")
    return dest


def _mode_for(dest):
    try:
        return stat.S_IMODE(os.stat(dest).st_mode)
    except FileNotFoundError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


def write_file(path, data, name="path"):
    """Write ``data`` to ``path`` atomically, as described in the module's docstring.

    Parameters
    ----------
    path : str or Path
    data : str or bytes
        Text is written as UTF-8.
    name : str
        The parameter or flag the path came from (named in the message).

    Returns
    -------
    pathlib.Path
        The file written (symlinks resolved).

    Raises
    ------
    OutputError
        One line: the target is refused (:func:`check_target`), or the write failed (its
        ``strerror``, e.g. "No space left on device"); no temporary file is left.
    """
    dest = check_target(path, name)
    data = data.encode("utf-8") if isinstance(data, str) else bytes(data)
    mode = _mode_for(dest)
    try:
        fd, tmp = tempfile.mkstemp(dir=dest.parent, prefix=f".{dest.name}.", suffix=".tmp")
    except OSError as exc:
        raise _fail(name, path, f"cannot write ({exc.strerror or exc})") from None
    try:
        try:
            os.fchmod(fd, mode)
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view):]
            os.fsync(fd)
        finally:
            os.close(fd)
        try:  # a FIFO or device put there while we wrote is not replaced either
            kind = _not_regular(os.stat(dest).st_mode)
        except FileNotFoundError:
            kind = None
        if kind is not None:
            raise _fail(name, path, f"{kind}, not a regular file: refused (only regular files are written)")
        os.replace(tmp, dest)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError) and not isinstance(exc, OutputError):
            raise _fail(name, path, f"cannot write ({exc.strerror or exc})") from None
        raise
    return dest
