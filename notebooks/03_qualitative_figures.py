# %% [markdown]
# # Qualitative figures
#
# A grid of camera panels with the ground-truth future projected through the
# calibrated fisheye, the goal, a bird's-eye inset and a caption; predicted
# modes are drawn by score with the best in green once a model gives them
# (here: three hand-made modes, to show the style). Then a short clip.

# %%
import numpy as np
from _nb import catalog_path, setup

from mimic_core.io import open_log
from mimic_core.io.discover import find_logs
from mimic_viz.figures import Modes, frame_figure, render_clip

logs, out = setup()
log_path = find_logs(logs)[0]
with open_log(log_path) as log:
    n = len(log.frames)
frames = [int(n * f) for f in (0.3, 0.5, 0.7, 0.9)]

# %% modes: (M, T, 2) ego-frame waypoints and scores
t = np.linspace(0, 1, 41)
modes = {
    frames[1]: Modes(
        np.stack([np.column_stack([8 * t, a * t**2]) for a in (0.0, 1.5, -1.5)]), np.array([0.6, 0.25, 0.15])
    )
}
fig = frame_figure(log_path, frames, out / "qualitative.pdf", catalog=catalog_path(logs), modes=modes)
png = frame_figure(log_path, frames, out / "qualitative.png", catalog=catalog_path(logs), modes=modes)
print("wrote", fig, png)

# %% a 2 s clip with the same overlays
clip = render_clip(log_path, out / "clip.mp4", start_s=1.0, end_s=3.0, catalog=catalog_path(logs))
print("wrote", clip)
assert fig.exists() and png.exists() and clip.exists()
