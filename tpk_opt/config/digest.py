"""Which launcher a table, a header, a report or a check record is for: the configuration digest.

The other half of the carrier's contract (:mod:`tpk_opt.config.carrier`: its units and its rule).
One digest, SHA-256 of the canonical JSON (sorted keys, no spaces) of ``{"config": ..., "valve": ...}``
as a table's metadata records a launcher (:func:`configuration_record`, which
:func:`tpk_opt.config.tablefile.table_meta` writes). The firmware header and its JSON form state it
of the table's ``meta`` (:func:`config_digest`); the design-review report and the gate's check
record of the pinned configuration (:func:`launcher_digest`, the same function of the same record):
for a table built with that configuration the two are one digest.

What a table leaves out, the digest leaves out: the keys added after tables were first written, at
the value their absence means (:data:`tpk_opt.config.keys.ADDED_KEYS`).
"""
from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from tpk_opt.config.keys import without_unset_added_keys
from tpk_opt.config.valve import GeometricValve

if TYPE_CHECKING:
    from tpk_opt.config.params import Launcher


def valve_points_sha256(points: Mapping[str, Any]) -> str:
    """SHA-256 of a measured valve characteristic's points as a table embeds them.

    Parameters
    ----------
    points : dict
        ``{"angles_deg": [...], "areas_mm2": [...]}`` (in this order).

    Returns
    -------
    str
        64 hexadecimal digits (of the compact JSON, keys in the given order).
    """
    return hashlib.sha256(json.dumps(points, separators=(",", ":")).encode()).hexdigest()


def valve_meta(launcher: Launcher) -> dict[str, Any]:
    """The valve characteristic as a table's metadata records it (a measured one by its points and
    their :func:`valve_points_sha256`).

    Parameters
    ----------
    launcher : Launcher

    Returns
    -------
    dict
    """
    valve = launcher.valve
    if isinstance(valve, GeometricValve):  # launcher.characteristic == "geometric"
        return {"characteristic": "geometric", "area_max_mm2": valve.area_max_mm2,
                "closing_angle_deg": valve.closing_angle_deg}
    points = {"angles_deg": list(valve.angles_deg), "areas_mm2": list(valve.areas_mm2)}
    return {"characteristic": "measured", **points, "sha256": valve_points_sha256(points)}


def configuration_record(launcher: Launcher) -> dict[str, Any]:
    """What a table records of the launcher it is built for: ``meta.config`` and ``meta.valve``.

    ``config`` is every key of ``launcher.to_dict()`` but the keys added after tables were first
    written where they hold the value their absence means
    (:func:`tpk_opt.config.keys.without_unset_added_keys`); ``valve`` is :func:`valve_meta`.

    Parameters
    ----------
    launcher : Launcher

    Returns
    -------
    dict
        ``{"config": {section: {key: value}}, "valve": {...}}`` (JSON-ready).
    """
    return {"config": without_unset_added_keys(launcher.to_dict()), "valve": valve_meta(launcher)}


def config_digest(meta: Mapping[str, Any]) -> str:
    """The configuration digest: SHA-256 of the canonical JSON (sorted keys, no spaces) of a table's
    ``config`` and ``valve``; it names the launcher a table is for.

    Parameters
    ----------
    meta : dict
        A table's metadata, or any mapping with ``"config"`` and ``"valve"``
        (:func:`configuration_record`).

    Returns
    -------
    str
        64 hexadecimal digits.
    """
    data = {"config": meta.get("config"), "valve": meta.get("valve")}
    return hashlib.sha256(json.dumps(data, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def launcher_digest(launcher: Launcher) -> str:
    """:func:`config_digest` of a configuration: of its :func:`configuration_record`, so it equals the
    digest of the metadata of a table built with it (the header's, the JSON export's).

    Parameters
    ----------
    launcher : Launcher

    Returns
    -------
    str
        64 hexadecimal digits.
    """
    return config_digest(configuration_record(launcher))
