"""Reading the text files users hand to tpk_opt (configurations, data, valve curves, tables)."""
from pathlib import Path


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
        Unreadable file, a directory, a binary file (NUL bytes), not UTF-8.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise error(f"{name} = {str(path)!r}: cannot read ({exc.strerror or exc})") from None
    if b"\0" in raw:
        raise error(f"{name} = {str(path)!r}: a binary file, not text")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(f"{name} = {str(path)!r}: not UTF-8 text (byte {exc.start})") from None
