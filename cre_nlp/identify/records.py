"""What was measured: records (time series or FRFs per channel) and the sensor map.

``Records`` holds the channels of one record file (``cre_nlp.io.records`` reads
and writes them: UFF 58, CSV, NumPy) or of a simulation
(``cre_nlp.data.simulate``); ``SensorMap`` says which channel measures which
model DOF, with which sign (``cre_nlp.io.sensors`` reads it from a sensors
file or from the records' own locations).  Identification
(``cre_nlp.identify.ssi``, ``cre_nlp.identify.frf``) turns them into modes.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Records", "SensorMap"]


@dataclass(frozen=True)
class Records:
    """Records of ``n_channels`` channels.

    ``data``: (n_samples, n_channels) float, in the file's units (time records), or
    (n_freq, n_channels) complex (FRFs, ``kind == "frf"``, ``freq`` the axis in Hz);
    ``fs``: sampling rate, Hz (time records); ``channels``: one name per channel;
    ``locations``: per channel ``(node, dof, sign)`` when the file gives it (UFF 58), else None;
    ``references``: per channel the excitation ``(node, dof, sign)`` of an FRF, else None;
    ``source``: the file name, for messages; ``t0``: time of the first sample, s.
    A channel without a location (a UFF scalar direction) has None in ``locations``.
    """

    data: np.ndarray
    fs: float | None
    channels: tuple
    locations: tuple | None = None
    kind: str = "time"
    freq: np.ndarray | None = None
    references: tuple | None = None
    source: str = "records"
    t0: float = 0.0

    @property
    def n_channels(self) -> int:
        """The number of channels."""
        return self.data.shape[1]

    @property
    def n_samples(self) -> int:
        """The number of samples (time records) or frequency lines (FRFs)."""
        return self.data.shape[0]

    @property
    def duration(self) -> float:
        """Record length, s (time records)."""
        return self.n_samples / self.fs

    @property
    def time(self) -> np.ndarray:
        """Time of each sample, s (time records)."""
        return self.t0 + np.arange(self.n_samples) / self.fs


@dataclass(frozen=True)
class SensorMap:
    """Which channel measures which model DOF.

    ``channels``: per sensor the 0-based column of ``Records.data``; ``sensors``: per sensor
    ``(node, dof)``; ``signs``: per sensor +1.0 or -1.0 (the channel times its sign is the
    DOF's motion); ``source``: the file they come from, for messages; ``names``: per sensor
    its channel's name; ``unused``: names of the channels no sensor uses.
    """

    channels: np.ndarray
    sensors: tuple
    signs: np.ndarray
    source: str = "sensors"
    names: tuple = ()
    unused: tuple = ()

    @property
    def n_sensors(self) -> int:
        """The number of sensors."""
        return len(self.sensors)

    def take(self, data: np.ndarray) -> np.ndarray:
        """The sensors' columns of ``data`` (n_rows, n_channels), signs applied: (n_rows, n_sensors)."""
        return np.asarray(data)[:, self.channels] * self.signs
