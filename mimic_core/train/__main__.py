"""``python -m mimic_core.train``: one training run, in one process or in each process torchrun starts.

Every field of :class:`~mimic_core.train.loop.TrainConfig` is an option
(``--batch-size 32``, ``--model '{"dropout": 0.0}'``, ``--logs A B``), on top
of an optional ``--config RUN.json`` (a TrainConfig as JSON; options given
override it). Under torchrun each process joins the process group and trains
its share of every global batch; rank 0 alone prints and writes.

Examples::

    python -m mimic_core.train --catalog cat.parquet --out runs/a --preset tiny --max-steps 100
    torchrun --nproc-per-node 4 -m mimic_core.train --catalog cat.parquet --out runs/a --batch-size 64
    torchrun --nnodes 2 --nproc-per-node 8 --rdzv-backend c10d --rdzv-endpoint HEAD:29500 \\
        -m mimic_core.train --out runs/a --resume

Output: with ``--json`` one JSON object on stdout at the end (rank 0);
progress on stderr, one line per logged step, or with ``--progress jsonl``
one JSON object per line (what ``mimic train --ddp`` reads to draw its bar).
A toolkit error is one ``error: ...`` line on stderr and exit code 1.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import warnings

from mimic_core.errors import ConfigError, LogWarning, MimicError

#: how each TrainConfig field's annotation is read from the command line
_PARSERS = {"str": str, "str | None": str, "int": int, "int | None": int, "float": float}


def _bool(text: str) -> bool:
    low = text.strip().lower()
    if low in ("1", "true", "yes", "on"):
        return True
    if low in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")


def build_parser() -> argparse.ArgumentParser:
    from mimic_core.train.loop import TrainConfig

    ap = argparse.ArgumentParser(
        prog="python -m mimic_core.train",
        description=__doc__.splitlines()[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--config", metavar="RUN.json", help="A TrainConfig as JSON (options given override it).")
    ap.add_argument("--resume", action="store_true", help="Continue the run in --out from its last checkpoint.")
    ap.add_argument("--json", action="store_true", help="Print one JSON object at the end (rank 0).")
    ap.add_argument(
        "--progress",
        choices=("text", "jsonl", "none"),
        default="text",
        help="Progress on stderr (rank 0): text lines, JSON lines or none.",
    )
    for f in dataclasses.fields(TrainConfig):
        flag = "--" + f.name.replace("_", "-")
        kind = str(f.type)
        if kind == "bool":
            ap.add_argument(flag, dest=f.name, type=_bool, metavar="BOOL")
        elif kind == "dict":
            ap.add_argument(flag, dest=f.name, type=json.loads, metavar="JSON")
        elif kind.startswith("tuple"):
            ap.add_argument(flag, dest=f.name, nargs="+", metavar="PATH")
        else:
            ap.add_argument(flag, dest=f.name, type=_PARSERS[kind])
    return ap


def config_from_args(args: argparse.Namespace):
    """The TrainConfig of ``--config`` (if any) with every option given on top."""
    from mimic_core.train.loop import TrainConfig

    base: dict = {}
    if args.config:
        try:
            with open(args.config) as fh:
                base = json.load(fh)
        except (OSError, ValueError) as e:
            raise ConfigError(f"{args.config}: cannot read the train config ({e})") from None
        base = base.get("train_config", base)  # a run.json holds it under train_config
    elif args.resume and args.out:  # resuming needs only the run directory: its run.json has the rest
        run_json = os.path.join(args.out, "run.json")
        try:
            with open(run_json) as fh:
                base = json.load(fh)["train_config"]
        except (OSError, ValueError, KeyError) as e:
            raise ConfigError(f"{run_json}: cannot read the run's settings ({e})") from None
    for f in dataclasses.fields(TrainConfig):
        v = getattr(args, f.name)
        if v is not None:
            base[f.name] = v
    missing = [n for n in ("catalog", "out") if n not in base]
    if missing:
        raise ConfigError(f"train config: {', '.join('--' + n for n in missing)} missing (or pass --config)")
    return TrainConfig.from_dict(base)


def _progress_printer(mode: str, every: int):
    if mode == "none":
        return None, None

    def emit(obj: dict, text: str) -> None:
        print(json.dumps(obj) if mode == "jsonl" else text, file=sys.stderr, flush=True)

    def on_progress(m: dict) -> None:
        if mode == "jsonl" or m["step"] % every == 0 or m["step"] == m["max_steps"]:
            val = f" val {m['val_loss']:.4f}" if m.get("val_loss") is not None else ""
            sps = f" {m['samples_per_s']:.1f} samples/s" if m.get("samples_per_s") else ""
            emit({"progress": m}, f"step {m['step']}/{m['max_steps']} loss {m['loss']:.4f}{val}{sps}")

    def on_cache(name: str, done: int, total: int) -> None:
        if mode == "jsonl" or done == total:
            emit({"cache": [name, done, total]}, f"cache {name}: {done}/{total} frames")

    return on_progress, on_cache


def main(argv: list[str] | None = None) -> int:
    from mimic_core.train import distributed as dist_

    args = build_parser().parse_args(argv)
    ctx = dist_.env_context()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always", LogWarning)
            warnings.showwarning = lambda m, c, *a, **k: print(f"warning: {m}", file=sys.stderr, flush=True)
            if not ctx.is_main:
                warnings.simplefilter("ignore")  # rank 0 shows them once
            from mimic_core.train.loop import train

            cfg = config_from_args(args)
            on_progress, on_cache = _progress_printer(args.progress if ctx.is_main else "none", cfg.log_interval)
            res = train(cfg, resume=args.resume, progress=on_progress, cache_progress=on_cache)
    except (MimicError, OSError) as e:
        print(f"error: {e}", file=sys.stderr, flush=True)
        return 1
    finally:
        dist_.teardown(ctx)
    if ctx.is_main:
        summary = {
            "run_dir": str(res.run_dir),
            "step": res.step,
            "checkpoint": str(res.checkpoint),
            "wall_s": round(res.wall_s, 1),
            "processes": ctx.world,
            **{k: v for k, v in res.metrics.items() if k != "max_steps"},
        }
        if args.json:
            print(json.dumps(summary), flush=True)
        else:
            print(
                f"{res.run_dir}: step {res.step}, train loss {summary.get('loss', float('nan')):.4f}; "
                f"checkpoint {res.checkpoint} ({res.wall_s:.0f} s, {ctx.world} processes)"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
