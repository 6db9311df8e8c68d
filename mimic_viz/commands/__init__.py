"""CLI commands, one module each; every module has ``register(app)``."""

# Import order is the order shown by `mimic --help`.
COMMANDS = ["info", "simulate", "curate", "stats", "view", "figure", "clip", "expand", "audit",
            "cache", "anchors", "train", "predict", "export", "baseline", "eval", "failures", "experiment"]
