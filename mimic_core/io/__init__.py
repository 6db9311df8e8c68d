"""Reading and writing robot logs (MCAP): ``open_log`` and ``LogWriter``."""

from mimic_core.io.frames import EgoState, EncodedImage, Frame, FrameIndex
from mimic_core.io.log import ChannelInfo, Log, open_log
from mimic_core.io.writer import LogWriter

__all__ = ["ChannelInfo", "EgoState", "EncodedImage", "Frame", "FrameIndex", "Log", "LogWriter", "open_log"]
