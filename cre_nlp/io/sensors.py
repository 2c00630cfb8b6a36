"""The sensor map of records: which channel measures which model DOF.

Sensors file (``read_sensors``), JSON::

    {"sensors": [{"channel": "A1", "node": 3, "dof": "uy"},
                 {"channel": 2, "node": 5, "dof": "ux", "sign": -1}, ...]}

``channel`` is a channel name or a 1-based channel number; without any
``channel``, sensor k is channel k.  ``dof`` is one of ``ux uy uz rx ry rz``
(``dof`` for a matrix model's numbered DOFs).  ``sign`` (+1 or -1, default
+1) multiplies the channel to give the model DOF's sense.  Channels no sensor
names are unused.  Without a sensors file, ``sensors_from_records`` takes
the UFF 58 locations; ``check_against_model`` checks either against the
model (nodes, supports, DOFs).

Anything wrong raises ``InputError`` with one line naming the file, the
sensor and the problem.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from cre_nlp.data.testdata import SENSOR_DOFS
from cre_nlp.errors import InputError
from cre_nlp.identify.records import Records, SensorMap
from cre_nlp.io.jsonfile import Checker, describe, known, read_json
from cre_nlp.io.record_checks import channel_name, fail
from cre_nlp.model.protocol import Model

__all__ = ["check_against_model", "read_sensor_dofs", "read_sensors", "sensors_from_records"]


def read_sensors(path: str | Path, records: Records) -> SensorMap:
    """Read a sensors file (JSON, see the module's description): which channel of ``records``
    measures which model node and DOF, with which sign."""
    data, name = read_json(path)
    ck = Checker(name)
    ck.obj(data, "", ("sensors",))
    items = ck.lst(data["sensors"], "sensors", nonempty=True)
    rname, n = records.source, records.n_channels
    index = {c: j for j, c in enumerate(records.channels)}
    channels, sensors, signs = [], [], []
    by_channel, by_dof = {}, {}
    named = None
    for k, item in enumerate(items):
        where = f"sensor {k + 1}"
        ck.obj(item, where, ("node", "dof"), ("channel", "sign"))
        has = "channel" in item
        if named is None:
            named = has
        elif has != named:
            ck.fail(where, f"{'has' if has else 'has no'} \"channel\" but sensor 1 {'has none' if has else 'has one'}; "
                           f"give it for every sensor or for none (then sensor k is channel k)")
        node = ck.integer(item["node"], f"{where}: node")
        dof = ck.dof(item["dof"], f"{where} (node {node})", names=SENSOR_DOFS)
        sign = 1.0
        if "sign" in item:
            s = item["sign"]
            if isinstance(s, bool) or not isinstance(s, (int, float)) or s not in (1, -1):
                ck.bad(f"{where}: sign", f"must be 1 or -1, got {describe(s)}")
            sign = float(s)
        if has:
            c = item["channel"]
            if isinstance(c, str):
                if c not in index:
                    hint = f" (channel number {c}: write it without quotes)" if c.strip().isdigit() else ""
                    ck.fail(where, f"unknown channel {describe(c)} in {rname}{hint}; known: {known(records.channels)}")
                j = index[c]
            elif isinstance(c, int) and not isinstance(c, bool):
                if not 1 <= c <= n:
                    ck.fail(where, f"channel {c} is out of range: {rname} has {n} channel{'s' if n != 1 else ''} "
                                   f"(1 to {n})")
                j = c - 1
            else:
                ck.bad(f"{where}: channel", f"must be a channel name (string) or a 1-based channel number "
                                            f"(integer), got {describe(c)}")
        else:
            if len(items) > n:
                ck.fail("", f"{len(items)} sensors but {rname} has {n} channel{'s' if n != 1 else ''}; give "
                            f"each sensor its \"channel\"")
            j = k
        if j in by_channel:
            ck.fail(where, f"channel {channel_name(records.channels[j])} is also sensor {by_channel[j] + 1}; "
                           f"a channel measures one DOF")
        if (node, dof) in by_dof:
            ck.fail(where, f"node {node} {dof} is listed twice (also sensor {by_dof[(node, dof)] + 1})")
        by_channel[j], by_dof[(node, dof)] = k, k
        channels.append(j)
        sensors.append((node, dof))
        signs.append(sign)
    return _sensor_map(records, channels, sensors, signs, name)


def read_sensor_dofs(path: str | Path, key: str = "sensors") -> list:
    """The (node, dof) pairs of a sensors or candidates file, JSON
    ``{"sensors": [{"node": 3, "dof": "uy"}, ...]}`` (``key`` "sensors" or "candidates"; a
    ``channel`` or ``sign`` per item is allowed and ignored): the DOFs a test plan measures."""
    data, name = read_json(path)
    ck = Checker(name)
    if isinstance(data, dict) and key not in data and ("sensors" in data or "candidates" in data):
        key = "sensors" if "sensors" in data else "candidates"
    ck.obj(data, "", (key,))
    items = ck.lst(data[key], key, nonempty=True)
    out, seen = [], {}
    for k, item in enumerate(items):
        where = f"{key} item {k + 1}"
        ck.obj(item, where, ("node", "dof"), ("channel", "sign"))
        node = ck.integer(item["node"], f"{where}: node")
        dof = ck.dof(item["dof"], f"{where} (node {node})", names=SENSOR_DOFS)
        if (node, dof) in seen:
            ck.fail(where, f"node {node} {dof} is listed twice (also item {seen[(node, dof)] + 1})")
        seen[(node, dof)] = k
        out.append((node, dof))
    return out


def _sensor_map(records, channels, sensors, signs, source):
    used = set(channels)
    return SensorMap(np.array(channels, dtype=np.int64), tuple(sensors), np.array(signs, dtype=float), source,
                     names=tuple(records.channels[j] for j in channels),
                     unused=tuple(c for j, c in enumerate(records.channels) if j not in used))


def sensors_from_records(records: Records) -> SensorMap:
    """The sensors the records' own locations give (UFF 58 response nodes and directions; a negative
    direction is sign -1).  Channels without a location (scalar) are unused."""
    name = records.source
    if records.locations is None or all(loc is None for loc in records.locations):
        fail(name, "the records give no sensor locations (UFF 58 response node and direction): "
                   "give --sensors FILE")
    channels, sensors, signs, first = [], [], [], {}
    for j, loc in enumerate(records.locations):
        if loc is None:
            continue
        node, dof, sign = loc
        if (node, dof) in first:
            fail(name, f"channels {channel_name(records.channels[first[(node, dof)]])} and {channel_name(records.channels[j])} "
                       f"both measure node {node} {dof}; give --sensors FILE to choose")
        first[(node, dof)] = j
        channels.append(j)
        sensors.append((int(node), str(dof)))
        signs.append(-1.0 if sign < 0 else 1.0)
    return _sensor_map(records, channels, sensors, signs, name)


_TAG = "<<sensors>>"
_SENSOR_MSG = re.compile(re.escape(_TAG) + r": sensor (\d+)(?: \(([^()]*)\))?(.*)$", re.DOTALL)


def check_against_model(sensor_map: SensorMap, model: Model) -> np.ndarray:
    """The model DOF index of each sensor (``ParametricModel.sensor_index``; a frame is taken by
    its ``parametric()``).  A sensor on a node not in the model, on a DOF fixed by a support or on
    a DOF the model lacks raises ``InputError`` naming the sensors' file, the sensor and its channel."""
    pm = model.parametric()
    try:
        return pm.sensor_index(sensor_map.sensors, source=_TAG)
    except InputError as exc:
        msg = str(exc)
        m = _SENSOR_MSG.match(msg)
        if m is None:
            raise InputError(msg.replace(_TAG, sensor_map.source)) from None
        k = int(m.group(1))
        ch = sensor_map.names[k - 1] if len(sensor_map.names) >= k else int(sensor_map.channels[k - 1]) + 1
        inner = f"channel {channel_name(ch)}" + (f", {m.group(2)}" if m.group(2) else "")
        raise InputError(f"{sensor_map.source}: sensor {k} ({inner}){m.group(3)}") from None
