# %% [markdown]
# # Scrubbing a log
#
# Open a log, look at one frame and its ego state, and make a Rerun recording
# with every layer: open the `.rrd` with `rerun FILE.rrd` and scrub the
# `frame` timeline. (Jupytext percent script: open as a notebook with
# jupytext, or run it as a plain script.)

# %%
from _nb import catalog_path, setup

from mimic_core.io import open_log
from mimic_core.io.discover import find_logs
from mimic_viz.excerpt import LogExcerpt
from mimic_viz.rerun import Output, view_logs

logs, out = setup()
log_path = find_logs(logs)[0]

# %% one frame, its state and what the overlays draw
with open_log(log_path) as log:
    excerpt = LogExcerpt(log, catalog=catalog_path(logs))
    i = len(excerpt.frame_numbers) // 2
    state = log.frames.state(int(excerpt.frame_numbers[i]))
    ov = excerpt.overlay(i)
    print(
        f"{log.name}: {len(excerpt.frame_numbers)} frames; frame {ov.frame_number} at "
        f"{excerpt.seconds_from_start(ov.t_ns):.2f} s, "
        f"v = {state.v:.2f} m/s, yaw = {state.yaw:.2f} rad"
    )
    print("future pixels (first piece):", ov.future_uv[0][:3].round(1) if ov.future_uv else "none in view")
    print("labels:", excerpt.labels_at(ov.t_ns))

# %% a recording with every layer, over the middle half of the log
start, end = 0.25 * log.duration_s, 0.75 * log.duration_s
(res,) = view_logs(
    [log_path], Output(save=out / "scrub.rrd"), layers="all", start_s=start, end_s=end, catalog=catalog_path(logs)
)
print({k: v for k, v in res.rows.items()}, "->", res.path)
assert res.rows["image"] > 0 and res.path.exists()
