"""The experiments' rows and scales are valid configs; run folders and table cells behave as documented."""

import math

import pytest

from mimic_core.experiment.plan import EXPERIMENTS, SCALES, Variant, run_name
from mimic_core.experiment.run import RunRecord
from mimic_core.experiment.table import cell, summarize_row
from mimic_core.model import preset


@pytest.mark.parametrize("scale", sorted(SCALES))
def test_every_trained_row_is_a_valid_model_config_at_every_scale(scale):
    sc = SCALES[scale]
    for rows in EXPERIMENTS.values():
        for v in rows:
            if v.trained:
                cfg = preset(sc.preset).replace(
                    **{**sc.model, **{k: tuple(x) if isinstance(x, list) else x for k, x in v.model.items()}}
                )
                assert cfg.architecture in ("mimic", "vint", "citywalker")
    heads = {v.name: (v.model.get("loss_heads"), v.head) for v in EXPERIMENTS["heads"]}
    assert heads["QF only"] == (["QF"], "QF") and heads["S only"] == (["S"], "S")


def test_run_folders_follow_settings_and_data_but_not_the_step_count():
    sc = SCALES["tiny"]
    mimic = EXPERIMENTS["main"][-1]
    data = {"catalog": [["log_000.mcap", "abc", "def"]], "corrective": [10, [-0.5, 0.5], 2]}
    name = run_name(mimic, sc, data)
    assert name == run_name(EXPERIMENTS["heads"][-1], sc, data) == run_name(EXPERIMENTS["data"][0], sc, data)
    assert name == run_name(mimic, sc.replace(max_steps=10), data)  # a longer run resumes a shorter one
    assert name == run_name(mimic, sc, {"catalog": data["catalog"]})  # no expansion: its count does not matter
    assert name != run_name(mimic, sc.replace(lr=1e-4), data)
    assert name != run_name(mimic, sc, {"catalog": [["log_000.mcap", "abd", "def"]]})
    corrective = EXPERIMENTS["data"][2]
    assert run_name(corrective, sc, data) != run_name(corrective, sc, {**data, "corrective": [11, [-0.5, 0.5], 2]})


def test_mean_and_sample_std_over_seeds_and_nan_left_out():
    v = Variant("X", "x")

    def rec(seed, ade):
        return RunRecord(
            v, seed, None, {"regular": {"samples": 7, "minADE_1s": ade, "mAP": float("nan")}}, False, False
        )

    s = summarize_row([rec(0, 0.10), rec(1, 0.14), rec(2, float("nan"))])["regular"]
    assert s["samples"] == 7
    ade = s["metrics"]["minADE_1s"]
    assert ade["mean"] == pytest.approx(0.12) and ade["std"] == pytest.approx(math.sqrt(0.0008))
    assert ade["values"] == [0.10, 0.14, None]
    assert cell(ade, seeds=3) == "0.120 ± 0.028"
    assert cell(s["metrics"]["mAP"], seeds=3) == "n/a"
    one = summarize_row([rec(0, 0.1)])["regular"]["metrics"]["minADE_1s"]
    assert one["std"] == 0.0 and cell(one, seeds=1) == "0.100"


#: Scale fields named as TrainConfig fields whose default deliberately differs from TrainConfig's
#: (each commented in Scale); preset, max_steps and model have no default a scale could take
SCALE_OWN_DEFAULTS = {"lr", "sample_weights", "online_ratio"}


def test_scale_training_fields_take_train_config_defaults():
    from dataclasses import MISSING, fields

    from mimic_core.experiment.plan import Scale
    from mimic_core.train.config import TRAIN_DEFAULTS

    shared = {f.name: f.default for f in fields(Scale) if f.name in TRAIN_DEFAULTS and f.default is not MISSING}
    assert {"batch_size", "weight_decay", "warmup_steps", "eval_interval"} <= set(shared)
    for name, default in shared.items():
        if name in SCALE_OWN_DEFAULTS:
            assert default != TRAIN_DEFAULTS[name], f"{name}: the same as TrainConfig's, drop it from the allow-list"
        else:
            assert default == TRAIN_DEFAULTS[name], name


def test_an_online_rows_collection_settings_are_valid_and_name_its_runs():
    """``Variant.collect`` holds CollectConfig fields; a row that sets some gets runs of its own, and a row
    that sets none keeps the run folder it had before the field existed (no ``collect`` in its settings)."""
    from mimic_core.eval.closed_loop.online import CollectConfig
    from mimic_core.experiment.plan import training_settings

    sc = SCALES["small"]
    rows = {v.key: v for v in EXPERIMENTS["closed-loop"]}
    for v in rows.values():
        CollectConfig(**v.collect)  # every row's settings are the collection's
    online, ey = rows["online"], rows["online-ey"]
    assert ey.collect == {"expert_yields": True} and ey.online_from == online.online_from and ey.optional
    both = rows["online-hg-ey"]
    assert both.collect == ey.collect and both.model == rows["online-hg"].model and both.online_from == "corrective-hg"
    assert "collect" not in training_settings(online, sc)["online"]
    assert training_settings(ey, sc)["online"]["collect"] == {"expert_yields": True}
    data = {"catalog": [["log_000.mcap", "abc", "def"]]}
    assert run_name(online, sc, data)[-8:] != run_name(ey, sc, data)[-8:]  # the settings' digests differ
    obs = rows["online-obs"]
    assert obs.collect == {"expert_foresight": "observed"} and obs.online_from == "corrective" and obs.optional
    both_obs = rows["online-obs-ey"]
    assert both_obs.collect == {**obs.collect, **ey.collect} and both_obs.online_from == "corrective"
    more = rows["online-r80"]
    assert CollectConfig(**{"routes": sc.online_routes, **more.collect}).routes == 80 != sc.online_routes
    crossed, obs_crossed = rows["online-x"], rows["online-obs-x"]
    assert crossed.collect == {"crossing_share": 1.0} and obs_crossed.collect == {**obs.collect, **crossed.collect}
    assert len({run_name(v, sc, data) for v in (online, ey, obs, both_obs, more, crossed, obs_crossed)}) == 7
    assert "expert_yields" not in CollectConfig().to_dict()  # collections made before it are reused
    assert CollectConfig(expert_yields=True).to_dict()["expert_yields"] is True


def test_optional_rows_run_only_when_named_and_a_bad_rows_list_fails_before_any_data(tmp_path):
    from mimic_core.errors import ConfigError
    from mimic_core.experiment.plan import variants
    from mimic_core.experiment.run import run_experiment

    every = {v.key for v in variants("closed-loop")}
    default = {v.key for v in variants("closed-loop", optional=False)}
    assert {"corrective-hg", "online-hg"} <= every - default and "online" in default
    hg = next(v for v in variants("closed-loop") if v.key == "online-hg")
    assert hg.online_from == "corrective-hg" and preset("cpu-small").replace(**hg.model).coarse_grid == 4
    assert preset("cpu-small").replace(**hg.model) == preset("cpu-small-hg")  # the preset's one change
    hg8 = next(v for v in variants("closed-loop") if v.key == "corrective-hg8")
    assert preset("cpu-small").replace(**hg8.model) == preset("cpu-small-hg8")
    with pytest.raises(ConfigError, match="add it to --rows"):
        run_experiment("closed-loop", tmp_path / "exp", SCALES["small"], only=["online-hg"])
    assert not (tmp_path / "exp").exists()  # nothing simulated
