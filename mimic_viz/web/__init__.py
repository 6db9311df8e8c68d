"""The viser web UI (``mimic serve``): scrub a log, inspect its layers, browse failures, ask "what if".

Modules, one concern each: :mod:`.root` (the served folder, nothing outside
it), :mod:`.logscene` (a log's per-frame arrays), :mod:`.layers` (the 3-D
scene), :mod:`.panels` (log picker, playback, layers), :mod:`.failures` (the
failure browser), :mod:`.hits` (a fleet query's hits), :mod:`.whatif` and :mod:`.whatif_panel` (re-synthesising
a shifted window and running the policy on it), :mod:`.session` (one
browser's state), :mod:`.app` (the server, its shared resources and the
sessions). Importing this package loads no viser; :class:`WebApp` does.
"""

from mimic_viz.web.app import ServeOptions, WebApp, is_loopback
from mimic_viz.web.root import RootError, ServedRoot

__all__ = ["RootError", "ServeOptions", "ServedRoot", "WebApp", "is_loopback"]
