"""The policy layers (modes, heads, anchors, errors) in a saved recording, on a tiny simulated log.

The policy's files are hand-made for the log (tests/viz/vizhelpers.py): 16
samples at 5 Hz with a 1 s gap between frames 28 and 48, three final modes
that drift sideways from the recorded future (the best by 0.3 m at 1 s), three
modes per anchor head, one QF mode, eight anchors per head.
"""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest
from rrd import rrd_rows, rrd_summary, rrd_timed_rows, rrd_verify
from vizhelpers import ANCHOR_K, FINAL_MODES, HEAD_K, write_policy_files

from mimic_core.errors import ConfigError
from mimic_core.eval.hold import HOLD_S
from mimic_viz import style
from mimic_viz.predictions import PolicyInputs
from mimic_viz.rerun import Output, entities, parse_layers, view_logs

pytestmark = pytest.mark.filterwarnings("ignore::mimic_core.errors.LogWarning")

FRAMES = np.r_[np.arange(0, 29, 4), np.arange(48, 80, 4)]  # 8 + 8 samples, a gap of 20 frames (1 s)


@pytest.fixture(scope="module")
def drive_log(tmp_path_factory):
    """4 s, 160x90, a clean drive (it starts from rest, then turns a little); log_001 beside it has no samples."""
    import warnings

    from mimic_core.sim.driver import QuirkConfig
    from mimic_core.sim.simulate import SimConfig, simulate_log

    q = QuirkConfig.clean()
    folder = tmp_path_factory.mktemp("drive")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for i in range(2):
            simulate_log(folder / f"log_00{i}.mcap", SimConfig(seconds=4.0, seed=2 + i, width=160, height=90, quirks=q))
    return folder / "log_000.mcap"


@pytest.fixture(scope="module")
def policy(drive_log, tmp_path_factory):
    inputs, frames = write_policy_files(drive_log, tmp_path_factory.mktemp("policy"), frames=FRAMES)
    assert list(frames) == list(FRAMES)
    return inputs


@pytest.fixture(scope="module")
def recording(drive_log, policy, tmp_path_factory):
    out = tmp_path_factory.mktemp("policy_rrd") / "policy.rrd"
    (res,) = view_logs([drive_log], Output(save=out), layers="pose,future,modes,heads,anchors,errors", policy=policy)
    return out, res


def _log_end_ns(path) -> int:
    from mimic_core.io import open_log

    with open_log(path) as log:
        return int(log.end_ns), log.frames.t_ns.copy()


def test_policy_layers_hold_the_right_entities_and_counts(recording, drive_log, policy):
    out, res = recording
    assert rrd_verify(out).returncode == 0
    s = rrd_summary(out)
    end_ns, frame_t = _log_end_ns(drive_log)
    assert frame_t[FRAMES[-1]] + HOLD_S * 1e9 > end_ns  # the last sample's modes run to the log's end: no clearing row
    # 16 samples drawn; one empty row clears the modes just past 0.5 s into the 1 s gap
    assert res.rows["modes"] == 16
    for ent in (entities.MODES, entities.IMAGE_MODES, *entities.HEAD_MODES.values()):
        assert s[f"/{ent}"]["rows"] == 17, ent
        assert {"frame", "log_time"} <= s[f"/{ent}"]["timelines"], ent
    rows = rrd_rows(out, f"/{entities.MODES}", "LineStrips3D:strips")
    assert [len(v) for _, v in rows] == [3] * 8 + [0] + [3] * 8
    assert [f for f, _ in rows] == [*FRAMES[:8], 39, *FRAMES[8:]]  # 28 + 0.5 s at 20 Hz = frame 38: still shown
    assert all(len(strip) == 41 for _, v in rows for strip in v)  # the robot, then 40 waypoints
    for head, ent in entities.HEAD_MODES.items():
        counts = [len(v) for _, v in rrd_rows(out, f"/{ent}", "LineStrips3D:strips")]
        k = 1 if head == "QF" else HEAD_K
        assert counts == [k] * 8 + [0] + [k] * 8, head
    # the anchors: static, one entity per head, under a frame that follows every pose sample
    assert s[f"/{entities.ANCHORS}"]["rows"] == res.rows["anchors"] == res.rows["pose"]
    for head, ent in entities.HEAD_ANCHORS.items():
        assert s[f"/{ent}"]["static"] and s[f"/{ent}"]["rows"] == 0, head
        (row,) = rrd_rows(out, f"/{ent}", "LineStrips3D:strips")
        from mimic_core.eval.contract import HEAD_STEPS

        assert len(row[1]) == ANCHOR_K and {len(a) for a in row[1]} == {HEAD_STEPS[head] + 1}, head
    # the errors: one point per sample with a value, as in the per-sample file
    errors = pl.read_parquet(policy.per_sample)
    for ent, col in (
        (entities.ERROR_MIN_ADE, "minADE_1s"),
        (entities.ERROR_MIN_FDE, "minFDE_1s"),
        (entities.ERROR_TP, "tp_1s"),
    ):
        assert s[f"/{ent}"]["rows"] == errors[col].drop_nulls().len() > 0, ent
    assert res.rows["errors"] == sum(errors[c].drop_nulls().len() for c in ("minADE_1s", "minFDE_1s", "tp_1s"))


def test_modes_lie_where_the_robot_goes_and_the_best_is_green(recording):
    """In 3-D the best mode is 0.3 m beside the recorded future at and after 1 s (its drift ramps up before):
    the ego-to-world transform and the times are right. The image holds the same modes, best last (on top)."""
    out, _ = recording
    # one strip per frame, 0.1 s steps from the frame's time
    futures = {f: v[0] for f, v in rrd_rows(out, f"/{entities.FUTURE}", "LineStrips3D:strips")}
    colors3 = rrd_rows(out, f"/{entities.MODES}", "LineStrips3D:colors")
    green = int.from_bytes(bytes(style.BEST_MODE.rgba()), "big")
    checked = 0
    for (frame, strips), (_, colors) in zip(rrd_rows(out, f"/{entities.MODES}", "LineStrips3D:strips"), colors3):
        if not strips:
            continue
        assert colors[-1] == green and green not in colors[:-1]  # the best, drawn last
        best = np.asarray(strips[-1])[:, :2]
        truth = np.asarray(futures[frame])[:, :2]
        np.testing.assert_allclose(best[0], truth[0], atol=1e-6)  # both start at the robot
        j = np.arange(1, 41)
        ok = 2 * j < len(truth)  # waypoint j (0.2 j s) against the truth at index 2 j, where the log has it
        d = np.hypot(*(best[j[ok]] - truth[2 * j[ok]]).T)
        np.testing.assert_allclose(d, FINAL_MODES[0][1] * np.minimum(1.0, j[ok] / 5.0), atol=2e-3)
        checked += 1
    assert checked == 16
    colors2 = rrd_rows(out, f"/{entities.IMAGE_MODES}", "LineStrips2D:colors")
    strips2 = rrd_rows(out, f"/{entities.IMAGE_MODES}", "LineStrips2D:strips")
    with_best = 0
    for (_, strips), (_, colors) in zip(strips2, colors2):
        if not strips:
            continue
        pts = np.concatenate([np.asarray(p) for p in strips])
        assert (pts >= 0).all() and (pts[:, 0] <= 160).all() and (pts[:, 1] <= 90).all()  # inside the image
        is_best = np.asarray(colors) == green
        if is_best.any():  # the best mode's pieces come last (drawn on top), and lie on the ground ahead:
            with_best += 1  # below the image's centre row, the horizon of a forward-looking camera
            assert is_best[np.argmax(is_best) :].all()
            assert all((np.asarray(p)[:, 1] > 45).all() for p, b in zip(strips, is_best) if b)
    assert with_best >= 8  # the robot starts from rest: at first its modes lie under the camera, out of view


def test_mode_colours_rank_by_score():
    cs = style.mode_colors([0.1, 0.6, 0.3])
    assert cs[1] == style.BEST_MODE
    assert cs[0] == style.MODE_RAMP_LOW  # the lowest score is the ramp's start
    assert cs[2] not in (style.MODE_RAMP_LOW, style.BEST_MODE)
    assert style.mode_colors([0.5, 0.5]) == [style.BEST_MODE, style.MODE_RAMP_HIGH]  # ties: the first is the best


#: final-mode scores with ties, cycled over the samples (the modes keep their offsets: 0.3, -1.5, 2.5 m)
TIED_SCORES = np.array([[0.4, 0.4, 0.2], [0.2, 0.5, 0.5], [0.3, 0.3, 0.3], [0.1, 0.3, 0.6]], np.float32)


@pytest.fixture(scope="module")
def tied_policy(drive_log, tmp_path_factory):
    scores = TIED_SCORES[np.arange(len(FRAMES)) % len(TIED_SCORES)]
    inputs, _ = write_policy_files(drive_log, tmp_path_factory.mktemp("tied"), frames=FRAMES, final_scores=scores)
    return inputs


def _latest_at(row_keys, row_values, keys) -> np.ndarray:
    """What a latest-at viewer shows at each key: the value of the last row at or before it, -1 before the first."""
    k = np.searchsorted(np.asarray(row_keys, np.int64), np.asarray(keys, np.int64), "right") - 1
    return np.where(k >= 0, np.asarray(row_values, np.int64)[np.clip(k, 0, None)], -1)


def test_the_viewers_show_the_same_sample_and_best_mode_at_every_frame(drive_log, tied_policy, tmp_path):
    """Rerun (its recording, on both timelines), the web UI (LogScene) and the Foxglove companion (the selection
    its image annotations are drawn by) show the same sample and the same best mode at every camera frame: over
    the 1 s gap, at the frame exactly HOLD_S after a sample, and where scores tie."""
    from mimic_core.foxglove import export
    from mimic_core.foxglove.palette import DEFAULT_PALETTE
    from mimic_core.io import open_log
    from mimic_viz.predictions import PolicyData
    from mimic_viz.web.logscene import LogScene

    (res,) = view_logs([drive_log], Output(save=tmp_path / "tied.rrd"), layers="modes", policy=tied_policy)
    with open_log(drive_log) as log:
        scene = LogScene(log, policy=PolicyData(tied_policy))
        lp, F = scene.policy, len(scene)
        frames = np.array([scene.frame_number(i) for i in range(F)])
        slot_modes = [lp.final.mode[j, np.flatnonzero(lp.final.mask[j])].tolist() for j in range(len(lp.t_ns))]
        # the web UI
        web = np.array([-1 if scene.sample_row(i) is None else scene.sample_row(i) for i in range(F)])
        web_best = [None if scene.modes(i) is None else scene.modes(i).best for i in range(F)]
        # the Foxglove companion
        policy = export._policy(list(tied_policy.predictions), list(tied_policy.samples), log)
        fox = export.shown_at(policy["t_ns"], scene.t_ns)
        fox_best = [
            None
            if s < 0
            else next(
                k
                for k, _, best in export._ordered(
                    policy["score"][s, np.flatnonzero(policy["mask"][s])], DEFAULT_PALETTE
                )
                if best
            )
            for s in fox
        ]
    # Rerun: the k-th row with modes is the k-th sample; its best is the mode labelled so
    rows = rrd_timed_rows(res.path, f"/{entities.MODES}", "LineStrips3D:labels")
    sample_of_row = np.cumsum([bool(labels) for _, _, labels in rows]) - 1
    sample_of_row[[not labels for _, _, labels in rows]] = -1
    assert sample_of_row.max() == len(lp.t_ns) - 1
    by_time = _latest_at([t for t, _, _ in rows], sample_of_row, scene.t_ns)
    by_frame = _latest_at([f for _, f, _ in rows], sample_of_row, frames)
    best_of_row = [
        None
        if not labels
        else slot_modes[s].index(int(next(x for x in labels if x.startswith("best ")).split(":")[0].rsplit(" ", 1)[1]))
        for (_, _, labels), s in zip(rows, sample_of_row)
    ]
    rerun_best = [None if s < 0 else best_of_row[list(sample_of_row).index(s)] for s in by_frame]

    assert web.tolist() == fox.tolist() == by_time.tolist() == by_frame.tolist()
    assert web_best == fox_best == rerun_best
    # what the comparison covers: the frame exactly 0.5 s after the sample of frame 28 shows it, the next does
    # not; the gap shows nothing until frame 48; ties go to the lower slot
    assert np.isclose(scene.t_ns[38] - scene.t_ns[28], HOLD_S * 1e9)
    assert web[38] == web[28] == 7 and (web[39:48] == -1).all() and web[48] == 8
    for i in np.flatnonzero(web >= 0):
        sc = lp.final.score[web[i], np.flatnonzero(lp.final.mask[web[i]])]
        assert web_best[i] == int(np.flatnonzero(sc == sc.max())[0])
    assert {len(np.flatnonzero(sc == sc.max())) for sc in lp.final.score} >= {2, 3}


def test_defaults_follow_the_inputs_given():
    assert not {"modes", "heads", "anchors", "errors"} & set(parse_layers(None))
    with_preds = parse_layers(None, {"predictions"})
    assert {"modes", "errors"} <= set(with_preds) and not {"heads", "anchors"} & set(with_preds)
    assert set(parse_layers(None, {"anchors"})) - set(parse_layers(None)) == {"anchors"}
    assert set(parse_layers(None, {"per_sample"})) - set(parse_layers(None)) == {"errors"}
    assert parse_layers("image,heads", {"predictions"}) == ("image", "heads")  # named layers are what is named


def test_predictions_need_their_samples(policy):
    with pytest.raises(ConfigError, match="--predictions needs --samples") as e:
        PolicyInputs(predictions=policy.predictions)
    assert str(policy.predictions[0]) in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(ConfigError, match="--samples is read with --predictions"):
        PolicyInputs(samples=policy.samples)


def test_skipped_layers_say_what_is_missing(drive_log, policy, tmp_path):
    (res,) = view_logs([drive_log], Output(save=tmp_path / "none.rrd"), layers="pose,modes,heads,anchors,errors")
    assert res.skipped == {
        "modes": "no --predictions given",
        "heads": "no --predictions given",
        "anchors": "no --anchors given",
        "errors": "no --per-sample or --predictions given",
    }
    # the other log of the folder has no sample in these files
    other = drive_log.parent / "log_001.mcap"
    (res,) = view_logs([other], Output(save=tmp_path / "other.rrd"), policy=policy)
    assert res.skipped["modes"] == "the SAMPLES have no sample of this log"
    assert res.skipped["errors"] == "the per-sample errors have no sample of this log"
    assert res.rows["anchors"] > 0  # the anchors belong to the policy, not to a log


def test_errors_without_a_per_sample_file_are_computed_from_the_final_modes(drive_log, policy, tmp_path):
    computed = PolicyInputs(policy.predictions, policy.samples)
    (res,) = view_logs([drive_log], Output(save=tmp_path / "computed.rrd"), policy=computed)
    (given,) = view_logs([drive_log], Output(save=tmp_path / "given.rrd"), policy=policy)
    assert res.rows["errors"] == given.rows["errors"] > 0
    a = [v for _, v in rrd_rows(res.path, f"/{entities.ERROR_MIN_FDE}", "Scalars:scalars")]
    b = [v for _, v in rrd_rows(given.path, f"/{entities.ERROR_MIN_FDE}", "Scalars:scalars")]
    np.testing.assert_allclose(np.ravel(a), np.ravel(b))
    np.testing.assert_allclose(np.ravel(a), FINAL_MODES[0][1], atol=2e-3)  # the best mode's drift at 1 s
    assert "heads" not in res.rows and "anchors" not in res.rows  # not given, not on by default


def test_a_range_cuts_the_samples(drive_log, policy, tmp_path):
    (res,) = view_logs(
        [drive_log], Output(save=tmp_path / "cut.rrd"), layers="modes", start_s=2.0, end_s=3.0, policy=policy
    )
    assert res.rows["modes"] == 3  # frames 48, 52, 56: 2.4, 2.6, 2.8 s
