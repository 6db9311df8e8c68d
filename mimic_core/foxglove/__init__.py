"""Companion MCAP files for Foxglove and Lichtblick: what the toolkit knows about a log, beside the log.

:func:`export_companion` reads one log (and optionally its curation catalog
and a policy's predictions) and writes a second MCAP, in Foxglove's protobuf
schemas and on the log's own clock, that Foxglove or Lichtblick open together
with the log: the robot's pose and the camera mount as frame transforms, the
recorded future and the goal as 3-D lines in the ego frame, the same future
(and the policy's modes) projected into the camera image as image annotations,
and the curation labels and abnormal flags as a JSON topic and log lines.
Topics and schemas: :data:`~mimic_core.foxglove.topics.TOPICS`; colours and
widths: :class:`CompanionPalette`. Imports no viewer.
"""

from mimic_core.foxglove.export import CompanionResult, export_companion
from mimic_core.foxglove.palette import DEFAULT_PALETTE, CompanionPalette
from mimic_core.foxglove.topics import TOPICS

__all__ = ["DEFAULT_PALETTE", "TOPICS", "CompanionPalette", "CompanionResult", "export_companion"]
