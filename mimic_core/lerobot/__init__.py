"""LeRobot datasets: the toolkit's samples written as a LeRobotDataset v3.0 folder (:func:`export_lerobot`),
and such folders read back without LeRobot, through pyarrow and PyAV (:func:`open_lerobot`), for
``mimic export-lerobot``, ``mimic info`` and ``mimic view``. See docs/lerobot.md."""

from __future__ import annotations

from mimic_core._lazy import lazy_getattr

_EXPORTS = {
    "LeRobotExport": "export",
    "export_lerobot": "export",
    "LeRobotFolder": "read",
    "open_lerobot": "read",
    "is_lerobot_folder": "format",
}
__all__ = sorted(_EXPORTS)
__getattr__ = lazy_getattr(__name__, _EXPORTS)
