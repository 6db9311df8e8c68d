"""Data-parallel helpers (``mimic_core.train.distributed``) and the torchrun entry point's options.

The two-process run itself (gloo on loopback, against one process) is in tests/cli/test_cli_train.py.
"""

from __future__ import annotations

import json

import pytest

from mimic_core.errors import ConfigError
from mimic_core.train import distributed as dist_
from mimic_core.train.__main__ import build_parser, config_from_args
from mimic_core.train.data import StepSampler


def test_each_rank_takes_its_share_of_every_global_batch():
    steps = StepSampler(50, 20, 8, corrective_ratio=0.25, seed=1, start_step=5, steps=3)
    shards = [list(dist_.DistributedStepSampler(steps, dist_.DistContext(r, 2, r))) for r in (0, 1)]
    for s, (a, b) in enumerate(zip(*shards)):
        whole = steps.batch(5 + s)
        assert len(a) == len(b) == 4
        assert a == whole[0::2] and b == whole[1::2]  # together: exactly the single process's batch
    assert len(dist_.DistributedStepSampler(steps, dist_.DistContext(0, 2, 0))) == 3
    with pytest.raises(ConfigError, match="batch_size=6 must divide by the 4 processes"):
        dist_.check_batch_size(dist_.DistContext(0, 4, 0), 6)


def test_torchrun_environment_and_dropout_seeds(monkeypatch):
    monkeypatch.delenv("WORLD_SIZE", raising=False)
    assert dist_.env_context() is dist_.SINGLE and not dist_.SINGLE.enabled
    monkeypatch.setenv("WORLD_SIZE", "4")
    monkeypatch.setenv("RANK", "3")
    monkeypatch.setenv("LOCAL_RANK", "1")
    ctx = dist_.env_context()
    assert (ctx.rank, ctx.world, ctx.local_rank, ctx.enabled, ctx.is_main) == (3, 4, 1, True, False)
    seeds = {dist_.step_seed(0, s, r) for s in range(3) for r in range(4)}
    assert len(seeds) == 12 and dist_.step_seed(0, 2, 1) == dist_.step_seed(0, 2, 1)


def test_entry_point_options_override_a_config_file_and_resume_reads_run_json(tmp_path):
    base = {"catalog": "c.parquet", "out": str(tmp_path / "run"), "preset": "tiny", "batch_size": 8}
    (tmp_path / "cfg.json").write_text(json.dumps(base))
    args = build_parser().parse_args(
        [
            "--config",
            str(tmp_path / "cfg.json"),
            "--batch-size",
            "16",
            "--model",
            '{"dropout": 0.0}',
            "--logs",
            "a",
            "b",
            "--backbone-cache",
            "false",
        ]
    )
    cfg = config_from_args(args)
    assert (cfg.catalog, cfg.preset, cfg.batch_size, cfg.model, cfg.logs, cfg.backbone_cache) == (
        "c.parquet",
        "tiny",
        16,
        {"dropout": 0.0},
        ("a", "b"),
        False,
    )
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "run.json").write_text(json.dumps({"train_config": cfg.to_dict()}))
    again = config_from_args(
        build_parser().parse_args(["--out", str(tmp_path / "run"), "--resume", "--max-steps", "9"])
    )
    assert again.batch_size == 16 and again.max_steps == 9
    with pytest.raises(ConfigError, match="--catalog, --out missing"):
        config_from_args(build_parser().parse_args([]))
