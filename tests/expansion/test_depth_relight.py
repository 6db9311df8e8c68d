import json
import math

import numpy as np
import pytest

from mimic_core.errors import ConfigError
from mimic_core.expansion.depth import (
    AutoDepth,
    DepthMap,
    GroundPlaneDepth,
    LogDepth,
    MonocularDepth,
    make_provider,
    pixel_rays,
)
from mimic_core.expansion.errors import DepthError, ExpansionError
from mimic_core.expansion.metrics import edge_similarity, psnr, ssim
from mimic_core.expansion.relight import (
    STYLES,
    ClassicRelighter,
    LearnedRelighter,
    foreground_mask,
    get_style,
    make_relighter,
    register_relighter,
    relight,
    temperature_gain,
)
from mimic_core.geometry import CameraMount, coco_front_camera
from mimic_core.io import open_log


def test_ground_prior_puts_points_on_the_ground_and_leaves_the_sky_unknown():
    cam, mount = coco_front_camera(64, 36), CameraMount(z=0.5, pitch=math.radians(5))
    dm = GroundPlaneDepth(max_range_m=30).estimate(cam, mount)
    assert dm.valid[-1].all() and not dm.valid[0].any()  # bottom row ground, top row sky
    rays = pixel_rays(cam)
    pts = rays[dm.valid] * (dm.depth[dm.valid] / rays[dm.valid][:, 2])[:, None]
    ego = mount.T_ego_cam.apply(pts)
    assert np.allclose(ego[:, 2], 0, atol=1e-6)
    assert np.all(np.linalg.norm(pts, axis=1) <= 30 + 1e-6)


def test_log_depth_matches_topic_and_errors_without_one(tiny_log, no_depth_log):
    with open_log(tiny_log) as log:
        dm = LogDepth()(log, 3)
        raw = log.frames.depth(3)
        assert np.allclose(dm.depth[dm.valid], raw[dm.valid]) and dm.valid.mean() > 0.5
        assert AutoDepth()(log, 3).source == "log"
    with open_log(no_depth_log) as log:
        with pytest.raises(DepthError, match="no depth"):
            LogDepth()(log, 0)
        assert AutoDepth()(log, 0).source == "ground"
    with pytest.raises(ConfigError, match="'laser'"):
        make_provider("laser")


def tiny_depth_anything(tmp_path, kind="relative"):
    from transformers import DepthAnythingConfig, DepthAnythingForDepthEstimation

    cfg = DepthAnythingConfig(
        backbone_config={
            "model_type": "dinov2",
            "hidden_size": 32,
            "num_hidden_layers": 2,
            "num_attention_heads": 2,
            "intermediate_size": 64,
            "patch_size": 14,
            "image_size": 56,
            "out_indices": [1, 2],
            "reshape_hidden_states": False,
        },
        reassemble_hidden_size=32,
        neck_hidden_sizes=[16, 32],
        reassemble_factors=[2, 1],
        fusion_hidden_size=16,
        head_hidden_size=8,
        depth_estimation_type=kind,
        max_depth=20,
    )
    import torch

    torch.manual_seed(0)
    model = DepthAnythingForDepthEstimation(cfg)
    path = tmp_path / f"da_{kind}"
    model.save_pretrained(path)
    return path


@pytest.mark.parametrize("kind", ["relative", "metric"])
def test_monocular_depth_from_a_local_checkpoint(tmp_path, tiny_log, kind):
    path = tiny_depth_anything(tmp_path, kind)
    prov = make_provider(f"mono:{path}")
    assert isinstance(prov, MonocularDepth) and prov.kind == kind
    prov.input_size = 28
    with open_log(tiny_log) as log:
        pred = prov.predict(log.frames.image(2))
        assert pred.shape == (54, 96) and pred.dtype == np.float32 and np.isfinite(pred).all()
        if kind == "relative":
            # the seeded random network's disparity falls with the ground prior's: a one-line error, not a
            # negative depth (the fit itself is tested in test_relative_depth_is_scaled_by_the_ground_prior)
            with pytest.raises(DepthError, match="does not fit the ground prior"):
                prov(log, 2)
            return
        dm = prov(log, 2)
    assert dm.depth.shape == (54, 96) and dm.valid.dtype == bool and dm.source == "mono"
    assert dm.valid.any()
    np.testing.assert_array_equal(dm.depth[dm.valid], pred[dm.valid])  # metric output is used as it is
    assert (dm.depth[~dm.valid] == 0).all()


def test_monocular_depth_bad_path(tmp_path):
    with pytest.raises(DepthError, match="no config.json"):
        MonocularDepth.from_pretrained(tmp_path)


def test_relative_depth_is_scaled_by_the_ground_prior():
    cam, mount = coco_front_camera(64, 36), CameraMount(z=0.5, pitch=math.radians(5))
    prior = GroundPlaneDepth().estimate(cam, mount)

    class Fake:  # a network that predicts 3 * disparity + 0.2 of the true flat ground
        def eval(self):
            return self

    m = MonocularDepth(Fake())
    m.predict = lambda rgb: np.where(prior.valid, 3.0 / np.maximum(prior.depth, 1e-3) + 0.2, 0.2).astype(np.float32)
    dm = m.estimate(np.zeros((36, 64, 3), np.uint8), cam, mount)
    both = dm.valid & prior.valid
    assert both.mean() > 0.3 and np.allclose(dm.depth[both], prior.depth[both], rtol=1e-3)


def scene_image():
    rng = np.random.default_rng(1)
    img = np.zeros((64, 64, 3), np.uint8)
    img[:] = (120, 140, 160)
    img[20:44, 10:30] = (220, 60, 40)
    img += rng.integers(0, 30, img.shape).astype(np.uint8)
    return img


@pytest.mark.parametrize("style", [s for s in STYLES if s != "none"] + ["temp:4500"])
def test_styles_change_light_but_keep_edges(style):
    img = scene_image()
    out = relight(img, style)
    assert out.shape == img.shape and out.dtype == np.uint8
    assert psnr(out, img) < 45  # something changed
    assert edge_similarity(img, out) > 0.9


def test_none_is_identity_and_foreground_changes_less():
    img = scene_image()
    assert relight(img, "none") is img
    sem = np.zeros((64, 64), np.uint8)
    sem[20:44, 10:30] = 2  # a person
    out = relight(img, "night", semantic=sem)
    fg = foreground_mask((64, 64), sem, feather_px=0) > 0.5
    d = np.abs(out.astype(float) - img.astype(float)).mean(-1)
    assert d[fg].mean() < 0.5 * d[~fg].mean()  # alpha_f = 0.1 vs alpha_b = 0.5
    depth = np.full((64, 64), 20.0, np.float32)
    depth[:8] = 1.0
    assert foreground_mask((64, 64), depth=depth, feather_px=0)[:8].all()


def test_style_errors_and_temperature():
    with pytest.raises(ConfigError, match="'disco'"):
        get_style("disco")
    with pytest.raises(ConfigError):
        get_style("temp:abc")
    r, g, b = temperature_gain(3000)
    assert r > 1 > b and g == 1
    with pytest.raises(ConfigError):
        make_relighter("nope")


def test_learned_relighter_loads_from_safetensors(tmp_path):
    import torch
    from safetensors.torch import save_file

    from mimic_core.expansion.relight import _relight_net

    cfg = {"architecture": "relight_net", "styles": ["dusk", "night"], "width": 4}
    torch.manual_seed(0)
    net = _relight_net(cfg)
    (tmp_path / "config.json").write_text(json.dumps(cfg))
    save_file(net.state_dict(), str(tmp_path / "model.safetensors"))
    r = make_relighter(f"model:{tmp_path}")
    assert isinstance(r, LearnedRelighter)
    img = scene_image()
    out = r(img, np.zeros((64, 64), np.float32), "dusk")
    assert out.shape == img.shape and out.dtype == np.uint8
    with pytest.raises(ConfigError):
        r(img, np.zeros((64, 64), np.float32), "rain")
    (tmp_path / "config.json").write_text(json.dumps({**cfg, "architecture": "unet9000"}))
    with pytest.raises(ExpansionError, match="unet9000"):
        LearnedRelighter.from_pretrained(tmp_path)
    with pytest.raises(ExpansionError, match="model.safetensors"):
        LearnedRelighter.from_pretrained(tmp_path / "missing")
    register_relighter("mine", ClassicRelighter)
    assert isinstance(make_relighter("mine"), ClassicRelighter)


def test_metrics():
    img = scene_image()
    assert psnr(img, img) == float("inf") and ssim(img, img) == pytest.approx(1.0)
    noisy = np.clip(img.astype(int) + 10, 0, 255).astype(np.uint8)
    assert 25 < psnr(img, noisy) < 30
    assert edge_similarity(img, noisy) > 0.99
    shifted = np.roll(img, 5, axis=1)
    assert edge_similarity(img, shifted) < 0.8
    assert np.isnan(psnr(img, img, np.zeros((64, 64), bool)))
    assert isinstance(DepthMap.from_depth(np.zeros((2, 2)), "x").coverage, float)


def test_relighting_is_the_one_call_and_builds_its_relighter_once():
    from mimic_core.expansion.relight import RelightConfig, Relighting, blend

    built = []

    def factory():
        built.append(1)
        return ClassicRelighter()

    register_relighter("counted", factory)
    cfg = RelightConfig(alpha_f=0.2, alpha_b=0.7, near_m=3.0, relighter="counted")
    r = Relighting(cfg)
    img = scene_image()
    sem = np.zeros((64, 64), np.uint8)
    sem[20:44, 10:30] = 2
    depth = np.full((64, 64), 20.0, np.float32)
    depth[:8] = 2.0
    outs = [r(img, s, semantic=sem, depth=depth) for s in ("dusk", "night", "dusk")]
    assert len(built) == 1  # one relighter for every image and style
    # the same as spelling the steps out with the config's values
    fg = foreground_mask((64, 64), sem, depth, near_m=3.0)
    want = blend(img, ClassicRelighter().styled(img, "dusk"), fg, 0.2, 0.7)
    np.testing.assert_array_equal(outs[0], want)
    np.testing.assert_array_equal(outs[0], outs[2])
    np.testing.assert_array_equal(r.foreground(img, sem, depth), fg)
    np.testing.assert_array_equal(r(img, "dusk", fg=fg), want)  # a mask computed once, reused
    assert r(img, "none") is img
    np.testing.assert_array_equal(relight(img, "dusk", semantic=sem, depth=depth, cfg=cfg), want)
    with pytest.raises(ConfigError, match="'disco'"):
        r(img, "disco")
