"""ModelConfig: presets, validation (quoted bad values), JSON round trip, hash."""

import json

import pytest

from mimic_core.errors import ConfigError
from mimic_core.model import PRESETS, ModelConfig, ViTConfig, config_hash, preset


def test_presets_have_the_stated_sizes():
    paper = PRESETS["paper"]
    assert paper.backbone == "dinov3"
    assert (
        paper.vit.hidden_size,
        paper.vit.num_heads,
        paper.vit.num_layers,
        paper.vit.num_register_tokens,
        paper.vit.patch_size,
    ) == (384, 6, 12, 4, 16)
    assert (paper.decoder_layers, paper.hidden, paper.anchors_per_horizon) == (4, 512, 64)
    assert (paper.history, paper.image_size, paper.horizons, paper.qf_steps) == (16, 256, (5, 10, 20, 40), 10)
    assert (paper.goal_mask_p, paper.token_mask_p, paper.final_modes) == (0.5, 0.2, 6)
    small = PRESETS["cpu-small"]
    assert small.backbone == "efficientnet-lite0" and small.pretrained and small.freeze_backbone
    assert PRESETS["tiny"].backbone == "small-cnn"
    assert paper.context_tokens == 16 + 64 + 3
    hg = PRESETS["cpu-small-hg"]
    assert hg.coarse_grid == 4 and hg.replace(coarse_grid=0) == small
    assert hg.context_tokens == small.context_tokens  # the grid enriches each history token, adds none


def test_coarse_grid_off_keeps_the_hash_of_configs_written_before_it():
    assert "coarse_grid" not in PRESETS["cpu-small"].to_dict()
    assert PRESETS["cpu-small-hg"].to_dict()["coarse_grid"] == 4
    assert "coarse_grid_channels" not in PRESETS["cpu-small-hg"].to_dict()
    hg8 = PRESETS["cpu-small-hg8"]
    assert hg8.to_dict()["coarse_grid_channels"] == 8 and hg8.replace(coarse_grid_channels=0) == PRESETS["cpu-small-hg"]


def test_grid_channels_need_a_grid():
    with pytest.raises(ConfigError, match="coarse_grid_channels=8 needs coarse_grid > 0"):
        PRESETS["cpu-small"].replace(coarse_grid_channels=8)
    with pytest.raises(ConfigError, match="coarse_grid_channels=-1 must be >= 0"):
        PRESETS["cpu-small-hg"].replace(coarse_grid_channels=-1)


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_json_round_trip_and_hash(name, tmp_path):
    c = PRESETS[name]
    again = ModelConfig.from_json(c.to_json())
    assert again == c and again.config_hash() == c.config_hash() == config_hash(c)
    path = tmp_path / "c.json"
    path.write_text(c.to_json())
    assert ModelConfig.from_json(path) == c


def test_hash_changes_with_any_field():
    c = PRESETS["tiny"]
    assert c.replace(hidden=64).config_hash() != c.config_hash()
    assert c.replace(nms_threshold_m=1.5).config_hash() != c.config_hash()
    assert len({p.config_hash() for p in PRESETS.values()}) == len(PRESETS)


@pytest.mark.parametrize(
    "changes, quoted",
    [
        ({"hidden": 100, "heads": 8}, "hidden=100"),
        ({"backbone": "resnet"}, "backbone='resnet'"),
        ({"goal_mask_p": 1.5}, "goal_mask_p=1.5"),
        ({"image_size": 250}, "image_size=250"),
        ({"horizons": (5, 10, 10, 40)}, "horizons=(5, 10, 10, 40)"),
        ({"final_modes": 99}, "final_modes=99"),
        ({"history": 0}, "history=0"),
        ({"history": 2.5}, "history=2.5"),
        ({"nms_threshold_m": -1.0}, "nms_threshold_m=-1.0"),
        ({"qf_steps": 41}, "qf_steps=41"),
        ({"fine_grid": 40}, "fine_grid=40"),
        ({"coarse_grid": -1}, "coarse_grid=-1"),
        ({"coarse_grid": 17}, "coarse_grid=17"),
        ({"coarse_grid": 2, "architecture": "vint"}, "coarse_grid=2"),
        ({"pretrained": True}, "pretrained=True"),  # dinov3 without a weights_dir
    ],
)
def test_bad_values_are_quoted(changes, quoted):
    with pytest.raises(ConfigError) as err:
        PRESETS["paper"].replace(**changes)
    assert quoted in str(err.value)
    assert "\n" not in str(err.value)


def test_vit_and_json_errors(tmp_path):
    with pytest.raises(ConfigError, match="hidden_size=100"):
        ViTConfig(hidden_size=100)
    with pytest.raises(ConfigError, match="unknown field.*'hiden'"):
        ModelConfig.from_json(json.dumps({"hiden": 3}))
    with pytest.raises(ConfigError, match="not valid JSON"):
        ModelConfig.from_json("{nope")
    with pytest.raises(ConfigError, match="cannot read"):
        ModelConfig.from_json(tmp_path / "missing.json")
    with pytest.raises(ConfigError, match="preset='huge'"):
        preset("huge")
