import numpy as np
import pytest

from mimic_core.errors import ConfigError
from mimic_core.expansion.synth import SynthConfig, WindowSynth
from mimic_core.expansion.vignette import Vignetting, estimate_vignetting
from mimic_core.geometry import coco_front_camera
from mimic_core.io import open_log


@pytest.fixture(scope="module")
def moving_log(tmp_path_factory):
    """An 8 s, 240x135 simulated log that keeps moving (quirks off): enough parallax for the fit."""
    from mimic_core.sim.driver import QuirkConfig
    from mimic_core.sim.simulate import SimConfig, simulate_log

    q = QuirkConfig.clean()
    return simulate_log(
        tmp_path_factory.mktemp("vig") / "moving.mcap", SimConfig(seconds=8.0, seed=5, width=240, height=135, quirks=q)
    ).path


def simulator_vignette(log) -> np.ndarray:
    """The simulator renderer's own darkening per pixel of the log's camera: (H, W)."""
    from mimic_core.sim.scene_render import SceneRenderer

    r = SceneRenderer(log.camera, log.mount)
    v = np.empty(r.W * r.H, np.float32)
    v[r.order] = r.vignette  # stored in the renderer's ray order
    return v.reshape(r.H, r.W)


def test_vignetting_estimated_from_the_log_matches_the_simulated_lens(moving_log):
    with open_log(moving_log) as log:
        s = WindowSynth(log, SynthConfig(depth="log"))
        w = s.states(np.asarray(log.frames.t_ns))
        v = estimate_vignetting(log, s.provider, w.poses, w.z, w.valid)
        assert not v.is_none and v.pairs >= 3
        truth = simulator_vignette(log)
        got = v.gain(log.camera)
        # up to a constant gain (exposure): compare relative to the centre
        H, W = truth.shape
        rel_t, rel_g = truth / truth[H // 2, W // 2], got / got[H // 2, W // 2]
        assert rel_t.min() < 0.75  # the simulated lens darkens its corners by a quarter and more
        assert np.abs(rel_g - rel_t).max() < 0.04
        # too little motion: no estimate
        still = np.repeat(w.poses[:1], len(w.poses), 0)
        assert estimate_vignetting(log, s.provider, still, w.z, w.valid).is_none


def test_undo_and_apply_are_inverse_and_leave_headroom():
    v = Vignetting(-0.16, -0.26, 0.04, 480, 270)
    cam = coco_front_camera(480, 270).scaled(256, 256)
    g = v.gain(cam)
    assert g[128, 128] > 0.99 and g[0, 0] < 0.75 and np.isclose(g.min(), v.floor, atol=0.01)
    img = np.random.default_rng(0).integers(0, 256, (256, 256, 3), dtype=np.uint8)
    back = v.apply(v.undo(img, cam), cam)
    assert np.abs(back.astype(int) - img)[img > 20].max() <= 1  # nothing saturates on the way
    flat = v.undo(v.apply(np.full((256, 256, 3), 200, np.uint8), cam), cam)
    assert flat.std() < 1.0  # a lens-darkened flat field comes back flat
    none = Vignetting.none()
    assert none.is_none and none.undo(img, cam) is img


def test_synth_undoes_the_lens_in_sources_and_puts_it_back_in_views(moving_log):
    with open_log(moving_log) as log:
        on = WindowSynth(log, SynthConfig(size=(64, 36), depth="log"))
        off = WindowSynth(log, SynthConfig(size=(64, 36), depth="log", vignetting="none"))
        k = 60
        assert not on.vignetting.is_none and off.vignetting.is_none
        # the source the warp reads is flattened, the original is kept as recorded
        assert np.array_equal(on.resized_original(k), off.source(k)[0])
        assert on.source(k)[0][0, 0].astype(int).sum() < on.resized_original(k)[0, 0].astype(int).sum() + 3
        # with no offset the lens round trip changes (almost) nothing
        a, b = on.render_frame(k, 0.0, 0.0, 0.0), off.render_frame(k, 0.0, 0.0, 0.0)
        ok = ~a.hole & ~b.hole
        assert np.abs(a.image.astype(int) - b.image)[ok].mean() < 1.5
    with pytest.raises(ConfigError, match="vignetting"):
        WindowSynth(log, SynthConfig(vignetting="maybe"))


def test_the_estimate_is_made_once_per_log_file(moving_log, monkeypatch):
    import mimic_core.expansion.synth as synth_mod

    calls = []
    real = synth_mod.estimate_vignetting
    monkeypatch.setattr(synth_mod, "estimate_vignetting", lambda *a, **k: calls.append(1) or real(*a, **k))
    synth_mod._VIGNETTING.clear()
    with open_log(moving_log) as log:
        first = WindowSynth(log, SynthConfig(depth="log")).vignetting
        again = WindowSynth(log, SynthConfig(depth="log")).vignetting  # a viewer's next request
        _ = WindowSynth(log, SynthConfig(depth="ground")).vignetting  # other depth: its own estimate
    assert first == again and len(calls) == 2
