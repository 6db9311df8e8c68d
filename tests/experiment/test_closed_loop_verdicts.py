"""The sentences under the closed-loop table: a baseline as good as the best MIMIC row is named."""

from mimic_core.experiment.closed_loop import verdicts


def row(key, name, goal, iv, std=None):
    """A table row as row_stats makes it: std 0 and one value for one training seed, three values else."""

    def cell(m):
        return {"mean": m, "std": std or 0.0, "values": [m] if std is None else [m - std, m, m + std]}

    return {"key": key, "name": name, "columns": {"goal_reaching": cell(goal), "interventions_per_400m": cell(iv)}}


def test_a_baseline_ahead_of_every_mimic_row_is_named_and_expansion_is_judged_by_the_std():
    table = [
        row("cv", "CV", 0.25, 12.0),
        row("goal-line", "Goal line", 0.10, 30.0),
        row("mimic", "MIMIC", 0.05, 35.0, 0.02),
        row("corrective", "MIMIC + corrective", 0.20, 20.0, 0.02),
    ]
    lines = verdicts(table)
    assert any(
        line.startswith("**CV reaches as many goals as every MIMIC row") and "MIMIC + corrective" in line
        for line in lines
    )
    assert any(line.startswith("**CV needs as few interventions") for line in lines)
    assert not any(line.startswith("**Goal line") for line in lines)  # behind the best MIMIC row on both
    assert any(
        "corrective against no expansion on goal reaching" in line and "(beyond the seeds' std)" in line
        for line in lines
    )
    # fewer interventions is better: 20 against 35 per 400 m with stds 0.02 is beyond them
    assert (
        "MIMIC + corrective against no expansion on interventions: 20.0 vs 35.0 per 400 m (beyond the seeds' std)."
        in lines
    )


def test_fewer_interventions_within_the_seeds_std_are_not_beyond_it():
    lines = verdicts(
        [row("mimic", "MIMIC", 0.10, 33.2, 10.6), row("corrective", "MIMIC + corrective", 0.25, 22.5, 5.9)]
    )
    assert (
        "MIMIC + corrective against no expansion on interventions: 22.5 vs 33.2 per 400 m (not beyond the seeds' std)."
        in lines
    )
    assert "MIMIC + corrective against no expansion on goal reaching: 25% vs 10% (not beyond the seeds' std)." in lines


def test_one_training_seed_is_not_judged_beyond_a_std_it_does_not_have():
    lines = verdicts([row("mimic", "MIMIC", 0.05, 30.0), row("corrective", "MIMIC + corrective", 0.10, 20.0)])
    assert lines == [
        "MIMIC + corrective against no expansion on goal reaching: 10% vs 5% "
        "(one training seed: no std to judge it by).",
        "MIMIC + corrective against no expansion on interventions: 20.0 vs 30.0 per 400 m "
        "(one training seed: no std to judge it by).",
    ]
