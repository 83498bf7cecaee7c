"""Reading the text files users hand to tpk_opt (configurations, data, valve curves, tables)."""
import stat
from pathlib import Path

#: Largest text file read [bytes]: far above any configuration, table or firings file.
MAX_BYTES = 64 * 2 ** 20


def read_text(path, name, error):
    """The text of a UTF-8 file (a leading byte-order mark is dropped).

    Parameters
    ----------
    path : str or Path
    name : str
        The parameter or key the file came from (the message says ``name = 'path': ...``).
    error : type
        The :class:`~tpk_opt.core.errors.TpkError` subclass raised.

    Raises
    ------
    error
        Unreadable file, a directory, a FIFO or device (it could block), larger than
        :data:`MAX_BYTES`, a binary file (NUL bytes), not UTF-8.
    """
    path = Path(path)
    try:
        mode = path.stat()
        if not stat.S_ISREG(mode.st_mode) and not stat.S_ISDIR(mode.st_mode):
            raise error(f"{name} = {str(path)!r}: not a regular file (a FIFO, socket or device)")
        if mode.st_size > MAX_BYTES:
            raise error(f"{name} = {str(path)!r}: {mode.st_size / 2 ** 20:.0f} MiB, larger than the "
                        f"{MAX_BYTES // 2 ** 20} MiB a tpk_opt file can be")
        raw = path.read_bytes()
    except OSError as exc:
        raise error(f"{name} = {str(path)!r}: cannot read ({exc.strerror or exc})") from None
    if b"\0" in raw:
        raise error(f"{name} = {str(path)!r}: a binary file, not text")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(f"{name} = {str(path)!r}: not UTF-8 text (byte {exc.start})") from None
