"""Reading and writing robot logs (MCAP): ``open_log`` and ``LogWriter``."""

from mimic_core.io.frames import EgoState, EncodedImage, Frame, FrameIndex
from mimic_core.io.log import ChannelInfo, Log, open_log

__all__ = ["ChannelInfo", "EgoState", "EncodedImage", "Frame", "FrameIndex", "Log", "LogWriter", "open_log"]


def __getattr__(name: str):
    # The writer on first use: reading a log (every viewer, `mimic info`) does not load the MCAP writer.
    if name == "LogWriter":
        from mimic_core.io.writer import LogWriter

        return LogWriter
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
