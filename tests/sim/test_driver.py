import math

import numpy as np
import pytest

from mimic_core.errors import ConfigError
from mimic_core.sim.driver import DT, QuirkConfig, behavior_labels, drive
from mimic_core.sim.world import generate_scene


@pytest.fixture(scope="module")
def long_drive():
    q = QuirkConfig(
        park_rate_per_min=1.0,
        reverse_rate_per_min=1.0,
        spin_rate_per_min=1.0,
        gps_jump_rate_per_min=2.0,
        heading_flip_rate_per_min=6.0,
    )
    sc = generate_scene(21, route_length_m=8 * 60 * 1.7 + 60)
    return sc, drive(sc, 8 * 60, 21, q), q


def test_cruise_and_stays_on_walkable_ground(long_drive):
    sc, tr, _ = long_drive
    moving = tr.v > 0.3
    assert 1.0 <= np.median(tr.v[moving]) <= 1.6
    assert tr.v.min() >= -2.2 - 1e-9 and tr.v.max() <= 1.7
    cls = sc.ground_class(tr.x, tr.y)
    assert np.isin(cls, [6, 7, 8, 10, 11, 12]).mean() > 0.99


def test_quirk_rates_as_configured(long_drive):
    _, tr, q = long_drive
    minutes = len(tr) * DT / 60

    def count(k):
        return sum(e["kind"] == k for e in tr.events)

    # Poisson counts: within 3.5 sigma of the configured rate
    for kind, rate in (("gps_jump", q.gps_jump_rate_per_min), ("parked", q.park_rate_per_min)):
        lam = rate * minutes
        assert abs(count(kind) - lam - (kind == "parked") * 0.5) <= 3.5 * math.sqrt(lam) + 1, (kind, count(kind), lam)
    assert count("reversing") >= 1 and count("spin_in_place") >= 1
    # heading flips only near the wrap; spins only while stationary
    assert np.all(np.abs(tr.yaw[tr.flags["heading_flip"]]) > math.pi - 0.3)
    assert np.all(np.abs(tr.v[tr.flags["spin_in_place"]]) <= 0.03)
    assert np.abs(tr.v[tr.flags["reversing"]]).max() <= 2.2 + 1e-9


def test_reversing_flags_follow_the_true_speed(long_drive):
    """The reversing quirk is active exactly while a manoeuvre really moves backwards, deceleration included."""
    _, tr, _ = long_drive
    flag = tr.flags["reversing"]
    ev = [e for e in tr.events if e["kind"] == "reversing"]
    assert len(ev) >= 2
    union = np.zeros(len(tr), bool)
    for e in ev:
        s, t = e["start"], e["end"]
        assert 0 <= s < t <= len(tr)
        union[s:t] = True
        assert np.all(tr.v[s:t] < 0)  # every flagged frame moves backwards
        assert s == 0 or tr.v[s - 1] >= 0  # from the first frame moving backwards...
        assert t == len(tr) or tr.v[t] >= 0  # ...until it has stopped going backwards
        assert t == len(tr) or tr.v[t - 1] > -0.2  # so the braking back to zero is inside
        assert e["max_mps"] == pytest.approx(-tr.v[s:t].min(), abs=1e-3) and e["max_mps"] <= 2.2 + 1e-9
    np.testing.assert_array_equal(union, flag)  # the flags are the events, nothing else
    # backward motion only comes from the manoeuvres: every frame with V < -0.05 is flagged
    assert np.all(flag[tr.v < -0.05])
    assert all(tr.abnormal_kind(k) == "reversing" for k in np.nonzero(flag)[0])


def test_gps_std_inflates_during_jumps(long_drive):
    """The reported GPS 1-sigma grows to about half of a jump's offset, then relaxes back."""
    _, tr, q = long_drive
    jumps = [e for e in tr.events if e["kind"] == "gps_jump"]
    assert jumps
    near = np.zeros(len(tr.gps_idx), bool)
    cap = np.full(len(tr.gps_idx), 1.25 * q.gps_noise_m)  # plausible: never above ~0.6 x the offset
    for e in jumps:
        inside = (tr.gps_idx >= e["start"]) & (tr.gps_idx < e["end"])
        around = (tr.gps_idx >= e["start"]) & (tr.gps_idx < e["end"] + 6 / DT)
        near |= around
        cap[around] = np.maximum(cap[around], 0.63 * e["offset_m"])
        std = tr.gps_std[inside]
        assert np.all(std >= 0.18 * e["offset_m"])  # the first fix of a jump reports about half
        assert np.median(std) >= 0.35 * e["offset_m"]
    assert np.all(tr.gps_std <= cap + 1e-9)
    calm = tr.gps_std[~near]
    assert calm.min() >= 0.85 * q.gps_noise_m - 1e-9 and calm.max() <= 1.25 * q.gps_noise_m + 1e-9


def test_reversing_events_from_the_speed():
    """Braking frames before, the deceleration after, a cut-off end and back-to-back manoeuvres."""
    from mimic_core.sim.driver import _reversing_events

    V = np.array([0.3, 0.1, 0.0, -0.08, -0.5, -0.2, -0.04, 0.0, 0.0, -0.1, -0.3, -0.1, -0.05, -0.2, -0.3])
    flag, events = np.zeros(len(V), bool), []
    # manoeuvre 1 starts braking at frame 0, its command ends at 4; 2 and 3 touch; 3 is cut off by the end
    _reversing_events(V, [(0, 4, 0.5), (8, 10, 0.3), (12, len(V) - 1, 0.4)], flag, events)
    assert [(e["start"], e["end"]) for e in events] == [(3, 7), (9, 15)]
    assert events[0]["max_mps"] == 0.5 and events[1]["peak_mps"] == 0.4 and events[1]["max_mps"] == 0.3
    np.testing.assert_array_equal(flag, V < 0)


def test_no_quirks():
    sc = generate_scene(3, route_length_m=200)
    tr = drive(sc, 60, 3, QuirkConfig.none())
    assert not any(f.any() for f in tr.flags.values()) and tr.events == []
    np.testing.assert_array_equal(tr.yaw_rec, tr.yaw)
    assert tr.v.min() >= 0


def test_labels_follow_the_true_trajectory(long_drive):
    _, tr, _ = long_drive
    lab = behavior_labels(tr)
    k = np.arange(len(tr) - 80)
    dist = np.array([np.hypot(np.diff(tr.x[i : i + 81]), np.diff(tr.y[i : i + 81])).sum() for i in k])
    dyaw = np.array([np.unwrap(tr.yaw[i : i + 81])[-1] - tr.yaw[i] for i in k])
    lab = np.array(lab)[k]
    assert np.all(dist[lab == "stopped"] < 0.5)
    assert np.all(dyaw[lab == "turn_left"] > math.radians(30))
    assert np.all(dyaw[lab == "turn_right"] < -math.radians(30))
    s = lab == "straight"
    assert np.all(np.abs(dyaw[s]) <= math.radians(30) + 1e-9) and np.all(dist[s] >= 0.5)
    assert {"stopped", "straight"} <= set(lab) and ({"turn_left", "turn_right"} & set(lab))


def test_config_validates():
    with pytest.raises(ConfigError, match="reverse_rate_per_min"):
        QuirkConfig(reverse_rate_per_min=-1)
    with pytest.raises(ConfigError, match="park_s"):
        QuirkConfig(park_s=(5.0, 1.0))


def test_the_driver_yields_to_people_crossing_its_path():
    """Worlds have people who walk across a route leg's sidewalk; the driver sees them coming (it looks
    ahead in time) and keeps those ahead of it clear of its footprint (contact: 0.35 m half length +
    0.25 m person radius = 0.6 m between centres) by a margin, before any sidestep of theirs. Someone
    who walks up beside it from behind and cuts across its back is not one it sees coming: in a log
    they step aside (:mod:`mimic_core.sim.clearance`)."""
    met = 0
    for seed in (0, 1, 2):
        sc = generate_scene(seed, route_length_m=260)
        crossers = [i for i, p in enumerate(sc.pedestrians) if p.kind == "across_path"]
        assert crossers
        d = drive(sc, 90, seed, QuirkConfig.none())
        for k in range(0, len(d.t_ns), 2):
            ped = sc.pedestrian_states(int(d.t_ns[k]))[crossers]
            dist = np.hypot(ped[:, 0] - d.x[k], ped[:, 1] - d.y[k])
            ahead = np.cos(d.yaw[k]) * (ped[:, 0] - d.x[k]) + np.sin(d.yaw[k]) * (ped[:, 1] - d.y[k]) > 0.0
            assert dist[ahead].min(initial=np.inf) > 0.7, (seed, k, dist[ahead].min(initial=np.inf))
            met += int((dist[ahead] < 3.0).any())
    assert met > 0  # the drives do meet them


def test_a_clean_drive_has_no_quirk_but_the_gps_noise():
    q = QuirkConfig.clean()
    assert q == QuirkConfig(
        park_start_prob=0.0,
        park_rate_per_min=0.0,
        reverse_rate_per_min=0.0,
        spin_rate_per_min=0.0,
        heading_flip_rate_per_min=0.0,
        gps_jump_rate_per_min=0.0,
    )
    assert q.gps_noise_m == QuirkConfig().gps_noise_m > 0 and QuirkConfig.none().gps_noise_m == 0
