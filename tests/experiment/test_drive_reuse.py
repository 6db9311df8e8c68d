"""An experiment reuses a finished drive only when it was made with the same settings, people included."""

from __future__ import annotations

import json

from mimic_core.eval.closed_loop.online import CollectConfig
from mimic_core.eval.closed_loop.pedestrians import PEOPLE_VERSION
from mimic_core.experiment.closed_loop import DriveJob, drive_job
from mimic_core.experiment.plan import SCALES, training_settings, variants


def _job(folder) -> DriveJob:
    return DriveJob(
        row="goal-line",
        seed=0,
        policy="goal-line",
        checkpoint=None,
        route_seed=3,
        length="short",
        routes=1,
        size=(64, 36),
        folder=str(folder),
    )


def test_a_drive_made_with_other_people_is_driven_again(tmp_path):
    job = _job(tmp_path / "drive")
    first = drive_job(job)
    assert first["settings"]["people_version"] == PEOPLE_VERSION
    done = tmp_path / "drive" / "job.json"
    assert json.loads(done.read_text())["settings"]["people_version"] == PEOPLE_VERSION

    # the same settings: the stored results, not a new drive
    results = tmp_path / "drive" / "results.json"
    results.write_text(json.dumps({**first, "marker": "stored"}))
    assert drive_job(job)["marker"] == "stored"

    # made with older people: driven again
    settings = json.loads(done.read_text())["settings"]
    done.write_text(json.dumps({"settings": {**settings, "people_version": PEOPLE_VERSION - 1}}))
    again = drive_job(job)
    assert "marker" not in again and again["settings"]["people_version"] == PEOPLE_VERSION
    assert again["summary"]["outcomes"] == first["summary"]["outcomes"]  # the same route, driven again


def test_collections_and_online_runs_name_the_people_they_met():
    assert CollectConfig().to_dict()["people_version"] == PEOPLE_VERSION
    sc = SCALES["small"]
    online = next(v for v in variants("closed-loop") if v.key == "online")
    assert training_settings(online, sc)["online"]["people_version"] == PEOPLE_VERSION
    # an offline row never met the closed loop's people: its run (and name) does not depend on them
    corrective = next(v for v in variants("closed-loop") if v.key == "corrective")
    assert "online" not in training_settings(corrective, sc)
