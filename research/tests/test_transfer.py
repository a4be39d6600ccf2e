import json
import shutil

import numpy as np
import pytest

from blurnav.runtime_py.policies import parse_policy
from blurnav.trainer.loop import run_episode
from research.transfer import episode_profile, gap_split, main, summarize_profiles


def _profile(cfg, hallway, spec: str) -> dict:
    res = run_episode(cfg, hallway, parse_policy(spec, cfg.policy), 1, record=True, runtime="c")
    return episode_profile(res, 1.0, cfg.learning.h_range[1], hallway.timeout_s)


def test_profile_of_a_fast_and_a_slow_constant(cfg, hallway):
    fast, slow = _profile(cfg, hallway, "constant:1"), _profile(cfg, hallway, "constant:0.4")
    assert fast["fast_share"] == 1.0 and fast["first_slow_d"] is None
    # the slow one is below the fastest action from its first tick, 8 m from the goal
    assert slow["slow_at_start"] and not fast["slow_at_start"]
    assert slow["fast_share"] == 0.0 and slow["first_slow_d"] == pytest.approx(8.0, abs=0.2)
    assert slow["success"] and slow["time_s"] > fast["time_s"]
    with pytest.raises(ValueError, match="recorded"):
        episode_profile(
            run_episode(cfg, hallway, parse_policy("constant:1", cfg.policy), 1), 1.0, -3, 150
        )


def test_the_interventions_change_what_they_say_and_nothing_else(cfg):
    from blurnav.runtime_py.features import Features
    from research.transfer import Braking, FastStart, ShiftedD

    p = FastStart(parse_policy("constant:0.2", cfg.policy), 7.5, 1.0)
    assert p(Features(7.9, 0.0, -5.0)) == 1.0
    assert p(Features(7.4, 0.0, -5.0)) == 0.2
    seen = []
    shifted = ShiftedD(lambda f: seen.append(f) or 0.3, 2.0)
    assert shifted(Features(1.5, 0.25, -6.0)) == 0.3
    assert (seen[0].d, seen[0].phi, seen[0].h) == (3.5, 0.25, -6.0)
    # first leg only: shifted until the first slow-down has ended, then on d; again next episode
    first = ShiftedD(lambda f: 0.2 if 6.0 < f.d < 7.0 else 1.0, 2.0, first_leg=True, fastest=1.0)
    ds = [5.5, 4.5, 4.2, 3.5, 6.5, 4.5]
    assert [first(Features(d, 0.0, -6.0)) for d in ds] == [1.0, 0.2, 0.2, 1.0, 0.2, 1.0]
    first.attach(None, None)
    assert first(Features(4.5, 0.0, -6.0)) == 0.2
    braking = Braking(lambda f: 1.0 if f.h < -6.0 else 0.1, 0.6, 0.3)
    assert [braking(Features(d, 0.0, h)) for d, h in ((0.5, -8.0), (0.5, -4.0), (0.7, -8.0))] == [
        0.3,
        0.1,
        1.0,
    ]


def test_a_goal_missed_is_an_estimate_at_the_goal_long_before_the_end():
    from blurnav.trainer.loop import EpisodeResult

    t = np.arange(0.0, 3.0, 0.1)
    passing = np.abs(1.0 - t) + 0.1  # the estimate on the goal at 1 s, the end at 2.9 s
    arriving = np.maximum(2.9 - t, 0.0) + 0.1  # within 0.2 m only in the last second

    def res(d):
        trace = {"t": t, "d": d, "h": np.full_like(t, -8.0), "v": np.ones_like(t)}
        return EpisodeResult(1, True, "goal", 2.9, 0, len(t), {**trace, "goal": np.zeros(len(t))})

    assert episode_profile(res(passing), 1.0, -4.5, 150, goal_threshold=0.2)["missed_goal"]
    assert not episode_profile(res(arriving), 1.0, -4.5, 150, goal_threshold=0.2)["missed_goal"]
    assert episode_profile(res(passing), 1.0, -4.5, 150)["missed_goal"] is None
    # only on the final waypoint: passing an intermediate one within 0.2 m is no miss
    r = res(passing)
    r.trace["goal"] = (t > 1.5).astype(float)
    assert not episode_profile(r, 1.0, -4.5, 150, goal_threshold=0.2)["missed_goal"]


def test_slowing_near_the_goal_is_below_the_fastest_action_near_the_final_waypoint():
    from blurnav.trainer.loop import EpisodeResult
    from research.transfer import NEAR_GOAL_D

    t = np.arange(0.0, 2.0, 0.1)
    d = 2.0 - t  # from 2 m to 0.1 m
    goal = np.zeros(len(t))

    def profile(v, goal=goal):
        trace = {"t": t, "d": d, "h": np.full_like(t, -8.0), "v": v, "goal": goal}
        return episode_profile(
            EpisodeResult(1, True, "goal", 2.0, 0, len(t), trace), 1.0, -4.5, 150
        )

    assert not profile(np.ones_like(t))["slow_near_goal"]
    assert not profile(np.where(d > 1.0, 0.2, 1.0))["slow_near_goal"]  # slow early, not near
    assert profile(np.where(d < NEAR_GOAL_D, 0.3, 1.0))["slow_near_goal"]
    # slow near an intermediate waypoint (goal 0), then on to the final one (goal 1) at 1 m/s
    late = t > 1.85
    v = np.where((d < NEAR_GOAL_D) & ~late, 0.3, 1.0)
    assert not profile(v, late.astype(float))["slow_near_goal"]
    assert profile(v, np.zeros(len(t)))["slow_near_goal"]


def test_summary_takes_medians_over_the_episodes_that_slow_down():
    base = dict(success=True, stops=0, fast_share=1.0, high_h_share=0.0, slow_at_start=False)
    base["slow_near_goal"] = False
    profiles = [
        {**base, "time_s": 10.0, "first_slow_d": None, "first_slow_h": None},
        {**base, "time_s": 70.0, "stops": 2, "first_slow_d": 5.0, "first_slow_h": -4.0},
        {**base, "time_s": 12.0, "first_slow_d": 3.0, "first_slow_h": -6.0},
    ]
    profiles[2]["slow_near_goal"] = True
    s = summarize_profiles(profiles)
    assert s["slow_near_goal"] == pytest.approx(1 / 3)
    assert s["slowed"] == pytest.approx(2 / 3)
    assert (s["first_slow_d"], s["first_slow_h"]) == (4.0, -5.0)
    assert s["long"] == pytest.approx(1 / 3) and s["with_stop"] == pytest.approx(1 / 3)
    assert s["time_mean_s"] == pytest.approx(92 / 3)


def test_gap_split_pairs_episodes_and_isolates_the_slow_starts():
    def ep(t, stops=0, slow=False):
        return {"time_s": t, "stops": stops, "slow_at_start": slow}

    base = [[ep(20.0, 2, True), ep(12.0)], [ep(11.0), ep(30.0, 3, True)]]
    matching = [[ep(10.0), ep(11.0)], [ep(11.0), ep(10.0, 1)]]
    g = gap_split(base, matching)
    assert g["gap_s"] == pytest.approx((10 + 1 + 0 + 20) / 4)
    assert g["gap_from_slow_start_s"] == pytest.approx((10 + 20) / 4)
    assert g["slow_at_start"] == 0.5 and g["stops_gap"] == pytest.approx(4 / 4)
    base[1][1]["missed_goal"] = True  # 30 s against 10 s
    g = gap_split(base, matching)
    assert g["missed_goal"] == 0.25 and g["gap_from_missed_goal_s"] == pytest.approx(20 / 4)
    with pytest.raises(ValueError):  # unpaired: a policy or an episode missing
        gap_split(base, matching[:1])


def test_transfer_replays_the_reproductions_own_evaluations(tmp_path, tiny_reproduction):
    shutil.copytree(tiny_reproduction.out, tmp_path, dirs_exist_ok=True)  # it changes a file
    argv = ["--policies", "2", "--cache", str(tmp_path), "--out", str(tmp_path)]
    argv += ["--episodes", "2", "--train-episodes", "1"]
    argv += ["--workers", "1", "--runtime", "py"]
    assert main(argv) == 0
    assert "yes, every one" in (tmp_path / "transfer.md").read_text()
    doc = json.loads((tmp_path / "transfer.json").read_text())
    rows = doc["rows"]
    assert sorted(doc["gap_split"]) == ["density10", "density70", "length2", "length4", "length6"]
    ivs = doc["interventions"]
    assert ivs["fast_start"]["summary"]["slow_at_start"] == 0.0  # forced fast from the start
    names = ("fast_start", "d_shift", "d_shift_first", "brake_4m", "brake")
    assert [ivs[k]["cell"] for k in names] == [
        "density10",
        "length6",
        "length6",
        "length4",
        "length2",
    ]
    assert [(r["learned"], r["tested"]) for r in rows][:3] == [
        ("hallway", "hallway"),
        ("hallway", "density10"),
        ("density10", "density10"),
    ]
    # an evaluation that the replay does not reproduce is reported, and the run fails
    ev = next((tmp_path / "evals").glob("hallway_000-*@length6-*.json"))
    doc = json.loads(ev.read_text())
    ev.write_text(json.dumps({**doc, "time_mean_s": doc["time_mean_s"] + 1.0}))
    assert main(argv) == 1
    assert "NO, 1 of" in (tmp_path / "transfer.md").read_text()
    # a reproduction without the policies asked for is a clear error
    with pytest.raises(SystemExit, match="no such policy"):
        main(["--policies", "3", *argv[2:]])
