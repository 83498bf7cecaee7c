"""Which launcher a table, a header or a check is for: the configuration digest.

One digest, SHA-256 of canonical JSON (sorted keys, no spaces) of a configuration and its valve
characteristic as a table's metadata records them (``{"config": ..., "valve": ...}``). The
firmware header and its JSON form state it of the table's ``meta`` (:func:`config_digest`), the
design-review report and the gate's check record of the pinned configuration
(:func:`launcher_digest`, the same digest of ``launcher.to_dict()`` and
:func:`~tpk_opt.config.tablefile.valve_meta`): for a table that passes the gate the two agree.
"""
import hashlib
import json

from tpk_opt.config.tablefile import valve_meta


def config_digest(meta):
    """SHA-256 of a table's configuration and valve (canonical JSON): which launcher it is for.

    Parameters
    ----------
    meta : dict
        A table's metadata, or any mapping with ``"config"`` and ``"valve"``.

    Returns
    -------
    str
        64 hexadecimal digits.
    """
    data = {"config": meta.get("config"), "valve": meta.get("valve")}
    return hashlib.sha256(json.dumps(data, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def launcher_digest(launcher):
    """:func:`config_digest` of a launcher: its configuration (``to_dict()``, the valve characteristic's
    path included) and its valve as a table records it (a measured one by its points and their SHA-256).

    Parameters
    ----------
    launcher : Launcher

    Returns
    -------
    str
        64 hexadecimal digits.
    """
    return config_digest({"config": launcher.to_dict(), "valve": valve_meta(launcher)})
