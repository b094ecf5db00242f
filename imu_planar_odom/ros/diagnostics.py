"""
``/diagnostics`` without diagnostic_updater: one ``DiagnosticStatus`` per node, built here.

The status, its name, ``hardware_id`` and key-value format: docs/operations.md, *Diagnostics*.
"""

from __future__ import annotations

from collections.abc import Mapping

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from imu_planar_odom.ros.conversions import ns_to_stamp

#: Level names for the log.
LEVEL_NAMES = {0: 'OK', 1: 'WARN', 2: 'ERROR', 3: 'STALE'}

#: The topic, absolute as diagnostic tools expect.
TOPIC = '/diagnostics'


def fmt(value: object) -> str:
    """Return a value as diagnostics text: floats with 6 significant digits, None as ''."""
    if value is None:
        return ''
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return f'{value:.6g}'
    return str(value)


def diagnostic_array(stamp_ns: int, name: str, hardware_id: str, level: int, message: str,
                     values: Mapping[str, object]) -> DiagnosticArray:
    """Return an array of one status with ``values`` as key-values (in their order)."""
    status = DiagnosticStatus(level=bytes([level]), name=name, message=message,
                              hardware_id=hardware_id)
    status.values = [KeyValue(key=k, value=fmt(v)) for k, v in values.items()]
    msg = DiagnosticArray(status=[status])
    ns_to_stamp(stamp_ns, msg.header.stamp)
    return msg


class LevelLog:
    """
    Log each change of level once: WARN and ERROR as warnings and errors, back to OK as info.

    :param logger: the node's logger.
    :param what: the status name, for the line.
    """

    def __init__(self, logger: object, what: str) -> None:
        self._logger = logger
        self._what = what
        self.level: int | None = None

    def update(self, level: int, message: str) -> None:
        """Log ``message`` if ``level`` differs from the previous one."""
        if level == self.level:
            return
        self.level = level
        text = f'diagnostics {LEVEL_NAMES.get(level, level)}: {message}'
        if level >= 2:
            self._logger.error(text)
        elif level == 1:
            self._logger.warning(text)
        else:
            self._logger.info(text)
