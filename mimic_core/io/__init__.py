"""Reading and writing robot logs (MCAP): ``open_log`` and ``LogWriter``."""

from mimic_core._lazy import lazy_getattr
from mimic_core.io.frames import EgoState, EncodedImage, Frame, FrameIndex
from mimic_core.io.log import ChannelInfo, Log, open_log

__all__ = ["ChannelInfo", "EgoState", "EncodedImage", "Frame", "FrameIndex", "Log", "LogWriter", "open_log"]

# The writer on first use: reading a log (every viewer, `mimic info`) does not load the MCAP writer.
__getattr__ = lazy_getattr(__name__, {"LogWriter": "writer"})
