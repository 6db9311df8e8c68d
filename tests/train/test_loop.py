"""The training loop: schedule, outputs, determinism for a seed, resume after SIGKILL equals an uninterrupted run."""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
import textwrap
import warnings
from dataclasses import replace
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from mimic_core.errors import ConfigError
from mimic_core.model import Anchors, load_checkpoint
from mimic_core.train.errors import TrainError
from mimic_core.train.loop import CSV_COLUMNS, TrainConfig, get_lr, latest_checkpoint, train

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


def _cfg(catalog, out, **kw) -> TrainConfig:
    base = dict(
        catalog=str(catalog),
        out=str(out),
        preset="tiny",
        max_steps=8,
        batch_size=4,
        eval_interval=4,
        eval_samples=8,
        ckpt_interval=3,
        log_interval=2,
        warmup_steps=2,
        workers=0,
        threads=1,
        seed=3,
    )
    base.update(kw)
    return TrainConfig(**base)


def _weights(ckpt: Path) -> dict[str, torch.Tensor]:
    return load_file(str(ckpt / "model.safetensors"))


def test_cosine_schedule_with_warmup():
    cfg = TrainConfig(catalog="c", out="o", lr=1e-3, min_lr_ratio=0.1, warmup_steps=10, max_steps=110)
    assert get_lr(0, cfg) == pytest.approx(1e-3 / 11)
    assert get_lr(9, cfg) == pytest.approx(1e-3 * 10 / 11)
    assert get_lr(10, cfg) == pytest.approx(1e-3)
    assert get_lr(60, cfg) == pytest.approx(0.55e-3)
    assert get_lr(110, cfg) == pytest.approx(1e-4)
    lrs = [get_lr(s, cfg) for s in range(10, 111)]
    assert all(a >= b for a, b in zip(lrs, lrs[1:]))
    with pytest.raises(ConfigError, match="batch_size=0"):
        TrainConfig(catalog="c", out="o", batch_size=0)


def test_run_outputs_and_determinism(sim_catalog, tmp_path):
    a = train(_cfg(sim_catalog, tmp_path / "a"))
    b = train(_cfg(sim_catalog, tmp_path / "b"))
    c = train(_cfg(sim_catalog, tmp_path / "c", seed=4))
    assert a.step == 8 and a.checkpoint.name == "step_000008"
    wa, wb, wc = _weights(a.checkpoint), _weights(b.checkpoint), _weights(c.checkpoint)
    assert all(torch.equal(wa[k], wb[k]) for k in wa)
    assert not all(torch.equal(wa[k], wc[k]) for k in wa)
    run = tmp_path / "a"
    # checkpoints: the model's own files plus the training state; only the newest two kept
    assert sorted(p.name for p in (run / "checkpoints").glob("step_*")) == ["step_000006", "step_000008"]
    assert latest_checkpoint(run) == run / "checkpoints" / "step_000008"
    assert {p.name for p in a.checkpoint.iterdir()} == {
        "model.safetensors",
        "config.json",
        "anchors.safetensors",
        "train_state.safetensors",
        "train_state.json",
    }
    _policy, anchors, extra = load_checkpoint(a.checkpoint)
    assert extra["step"] == 8 and extra["split_info"]["scheme"] == "time_blocks" and extra["catalog_hash"]
    assert anchors.k == 8 and torch.equal(anchors["L"], Anchors.load(run / "anchors.safetensors")["L"])
    meta = json.loads((run / "run.json").read_text())
    assert meta["train_config"]["seed"] == 3 and meta["train_data"]["regular"] > 0
    with open(run / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == CSV_COLUMNS
    assert [int(r["step"]) for r in rows] == [2, 4, 6, 8]
    assert all(r["train_loss"] for r in rows) and [bool(r["val_loss"]) for r in rows] == [False, True, False, True]
    assert float(rows[-1]["val_minade_1s"]) > 0
    events = list((run / "tb").glob("events.out.tfevents.*"))
    assert events and events[0].stat().st_size > 100
    # an existing run is not overwritten
    with pytest.raises(TrainError, match="already holds a run"):
        train(_cfg(sim_catalog, tmp_path / "a"))


def test_resume_after_kill_equals_an_uninterrupted_run(sim_catalog, tmp_path):
    full = train(_cfg(sim_catalog, tmp_path / "full", max_steps=10))
    killed = tmp_path / "killed"
    # a real interruption: the training process SIGKILLs itself at step 5 (after the step-3 checkpoint)
    script = (
        textwrap.dedent(f"""
        import os, signal, warnings
        warnings.simplefilter("ignore")
        from mimic_core.train.loop import TrainConfig, train
        cfg = TrainConfig(**{json.dumps(_cfg(sim_catalog, killed, max_steps=10).to_dict())!s})
        train(cfg, on_step=lambda s: os.kill(os.getpid(), signal.SIGKILL) if s == 5 else None)
    """)
        .replace(": null", ": None")
        .replace(": true", ": True")
        .replace(": false", ": False")
    )
    proc = subprocess.run(
        [sys.executable, "-c", script],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
        env={**__import__("os").environ, "PYTHONPATH": str(ROOT)},
    )
    assert proc.returncode == -signal.SIGKILL, proc.stderr[-2000:]
    assert latest_checkpoint(killed).name == "step_000003"  # steps 4 and 5 are lost (less than one interval)
    res = train(TrainConfig(catalog=str(sim_catalog), out=str(killed), max_steps=10), resume=True)
    assert res.step == 10
    wf, wk = _weights(full.checkpoint), _weights(res.checkpoint)
    assert wf.keys() == wk.keys() and all(torch.equal(wf[k], wk[k]) for k in wf)
    sf, sk = (
        load_file(str(full.checkpoint / "train_state.safetensors")),
        load_file(str(res.checkpoint / "train_state.safetensors")),
    )
    assert all(torch.equal(sf[k], sk[k]) for k in sf)
    with open(tmp_path / "full" / "metrics.csv") as f1, open(killed / "metrics.csv") as f2:
        r1, r2 = list(csv.DictReader(f1)), list(csv.DictReader(f2))
    assert [r["step"] for r in r1] == [r["step"] for r in r2]  # the lost steps' rows were dropped, then redone
    assert [r["train_loss"] for r in r1] == [r["train_loss"] for r in r2]
    assert [r["val_loss"] for r in r1] == [r["val_loss"] for r in r2]
    with pytest.raises(TrainError, match="nothing to resume"):
        train(_cfg(sim_catalog, tmp_path / "none"), resume=True)


def test_corrective_and_relit_training_runs(sim_catalog, sim_expansions, tmp_path):
    res = train(
        _cfg(
            sim_catalog, tmp_path / "r", max_steps=3, expansions=str(sim_expansions), relight=True, corrective_ratio=0.5
        )
    )
    meta = json.loads((tmp_path / "r" / "run.json").read_text())
    assert meta["train_data"]["corrective"] > 0 and meta["train_config"]["relight"] is True
    assert res.step == 3


def test_anchors_from_a_file_must_fit_the_preset(sim_catalog, tmp_path):
    first = train(_cfg(sim_catalog, tmp_path / "a", max_steps=2))
    again = train(_cfg(sim_catalog, tmp_path / "b", max_steps=2, anchors=str(tmp_path / "a" / "anchors.safetensors")))
    assert torch.equal(
        Anchors.load(first.checkpoint / "anchors.safetensors")["M"],
        Anchors.load(again.checkpoint / "anchors.safetensors")["M"],
    )
    with pytest.raises(ConfigError, match="anchors have k=8"):
        train(
            replace(
                _cfg(sim_catalog, tmp_path / "c", max_steps=2, anchors=str(tmp_path / "a" / "anchors.safetensors")),
                model={"anchors_per_horizon": 6},
            )
        )


def test_cached_backbone_features_train_like_images(sim_catalog, tmp_path):
    # a frozen (randomly initialised, seeded) small CNN: the run trains on its cached per-frame outputs
    frozen = {"freeze_backbone": True}
    fast = train(_cfg(sim_catalog, tmp_path / "f", max_steps=4, model=frozen))
    slow = train(_cfg(sim_catalog, tmp_path / "i", max_steps=4, model=frozen, backbone_cache=False))
    assert json.loads((tmp_path / "f" / "run.json").read_text())["backbone_features_cached"] is True
    assert json.loads((tmp_path / "i" / "run.json").read_text())["backbone_features_cached"] is False
    wf, wi = _weights(fast.checkpoint), _weights(slow.checkpoint)
    assert all(torch.allclose(wf[k], wi[k], atol=1e-5) for k in wf)
    assert fast.metrics["val_loss"] == pytest.approx(slow.metrics["val_loss"], rel=1e-4)


def test_fused_adamw_matches_the_per_parameter_loop():
    """make_optimizer's fused AdamW takes the steps the default per-parameter AdamW takes."""
    from mimic_core.model import MimicPolicy, preset
    from mimic_core.model.synthetic import synthetic_anchors
    from mimic_core.train.loop import make_optimizer

    torch.manual_seed(0)
    config = preset("tiny")
    policies = [MimicPolicy(config, synthetic_anchors(config, n=100)) for _ in range(2)]
    policies[1].load_state_dict(policies[0].state_dict())
    cfg = TrainConfig(catalog="c", out="o", lr=1e-2, weight_decay=0.1)
    fused = make_optimizer(policies[0], cfg)
    assert fused.defaults["fused"] is True
    groups = [
        {
            "params": [p for p in policies[1].parameters() if p.requires_grad and p.ndim >= 2],
            "weight_decay": cfg.weight_decay,
        },
        {"params": [p for p in policies[1].parameters() if p.requires_grad and p.ndim < 2], "weight_decay": 0.0},
    ]
    plain = torch.optim.AdamW(groups, lr=cfg.lr, betas=(0.9, 0.95), foreach=False)
    g = torch.Generator().manual_seed(1)
    for _ in range(5):
        grads = [torch.randn(p.shape, generator=g) for p in policies[0].parameters() if p.requires_grad]
        for policy, opt in zip(policies, (fused, plain)):
            for p, grad in zip((p for p in policy.parameters() if p.requires_grad), grads):
                p.grad = grad.clone()
            opt.step()
    for (name, a), b in zip(policies[0].named_parameters(), policies[1].parameters()):
        torch.testing.assert_close(a, b, atol=1e-6, rtol=1e-5, msg=name)


def test_resume_refuses_weights_that_do_not_match_the_model(tmp_path):
    """A checkpoint whose layer names differ from the model's (a renamed layer) stops the resume with one line
    naming the file and the keys, instead of resuming from the model's random initial weights."""
    from safetensors.torch import save_file

    from mimic_core.model import PRESETS, CheckpointError, build_policy
    from mimic_core.model.synthetic import synthetic_anchors
    from mimic_core.train.loop import load_state, make_optimizer, save_state

    config = PRESETS["tiny"]
    anchors = synthetic_anchors(config, seed=0, n=400)
    policy = build_policy(config, anchors)
    opt = make_optimizer(policy, TrainConfig(catalog="c", out="o"))
    ckpt = save_state(tmp_path / "checkpoints", 3, policy, anchors, opt, torch.Generator().manual_seed(1), {}, keep=2)
    assert load_state(ckpt, build_policy(config, anchors), opt, torch.Generator())[0] == 3  # the same names: fine
    state = _weights(ckpt)
    renamed = next(k for k in state if k.startswith("decoder."))
    state["renamed." + renamed] = state.pop(renamed)
    save_file(state, str(ckpt / "model.safetensors"))
    with pytest.raises(CheckpointError) as e:
        load_state(ckpt, build_policy(config, anchors), opt, torch.Generator())
    line = str(e.value)
    assert "\n" not in line and line.startswith(f"{ckpt / 'model.safetensors'}: weights do not fit the run's model")
    assert f"1 missing weight(s) {renamed!r}" in line and f"1 unexpected weight(s) {'renamed.' + renamed!r}" in line
