import json
import math
from pathlib import Path

import numpy as np
import pytest

from blurnav.runtime_py.features import Features
from blurnav.runtime_py.policies import PolicyError, parse_policy
from blurnav.sim.blur import detection_probability
from blurnav.trainer.config import load_config
from blurnav.trainer.loop import run_episode
from research.oracle import KINDS, PERFECT_CAMERA, PULSE_AT_S, main, pulse_start, slow_spells


def test_oracle_slows_exactly_while_the_estimate_is_off(cfg, hallway):
    err = 0.05
    policy = parse_policy(f"oracle:{err:g},0.2", cfg.policy, KINDS)
    r = run_episode(cfg, hallway, policy, 3, record=True, runtime="c")
    tr = r.trace
    off = np.hypot(*(tr["est"][:, :2] - tr["true"][:, :2]).T) > err
    decide = np.arange(len(off)) % cfg.decision_ticks == 0
    assert np.array_equal(tr["v"][decide], np.where(off[decide], 0.2, 1.0))
    assert off[decide].any() and not off[decide].all()  # both speeds were chosen


def test_oracle_extremes_are_the_constant_policies(cfg, hallway):
    def time(spec: str) -> float:
        return run_episode(
            cfg, hallway, parse_policy(spec, cfg.policy, KINDS), 2, runtime="c"
        ).time_s

    assert time("oracle:1e9,0.1") == time("constant:1")
    assert time("oracle:0,0.3") == time("constant:0.3")  # the estimate is never exact


def test_oracle_needs_the_world_and_a_valid_spec(cfg):
    p = parse_policy("oracle:0.1,0.2", cfg.policy, KINDS)
    with pytest.raises(RuntimeError, match="attach"):
        p(Features(3.0, 0.0, -8.0))
    for bad in ("oracle:0.1", "oracle:-1,0.2", "oracle:0.1,0", "oracle:nan,0.2", "oracle:a,b"):
        with pytest.raises(PolicyError, match="E,LOW"):
            parse_policy(bad, cfg.policy, KINDS)


def test_slow_spells_and_the_perfect_camera():
    v = np.array([0.1, 0.1, 1.0, 1.0, 0.2, 1.0, 0.4, 0.4, 0.4])
    assert slow_spells(v, 1.0, 0.1) == pytest.approx([0.2, 0.1, 0.3])
    assert slow_spells(np.ones(4), 1.0, 0.1) == []
    blur = load_config(None, PERFECT_CAMERA).blur
    assert all(detection_probability(v, blur) == 1.0 for v in (0.0, 0.3, 1.0, 1.2))


def test_oracle_main_writes_its_table(tmp_path):
    kept = Path(__file__).parents[2] / "tests" / "data" / "sweep_hallway.json"  # make sweep's
    sweep = json.loads(kept.read_text())
    args = ["--episodes", "2", "--workers", "1", "--out", str(tmp_path), "--dual", str(kept)]
    args += ["--errors", "0.1", "--lows", "0.2", "--duals", "-6", "--pulse-episodes", "1"]
    assert main(args) == 0
    out = json.loads((tmp_path / "oracle.json").read_text())
    rows = {(r["policy"], r["tick"], r["perfect_camera"]): r for r in out["rows"]}
    floor = rows[("constant:1", False, True)]["time_mean_s"]
    assert out["target_s"] == pytest.approx(1.28 * floor)
    assert set(rows) == {
        ("constant:1", False, True),
        (sweep["best_dual"]["policy"], False, False),
        ("oracle:0.1,0.2", False, False),
        ("oracle:0.1,0.2", True, False),
        ("dual:-6", True, False),
    }
    assert rows[("dual:-6", True, False)]["decision_period_s"] == pytest.approx(0.1)
    floor = rows[("constant:1", False, True)]
    assert floor["spells_per_episode"] == 0.0 and floor["success_rate"] == 1.0
    assert all(math.isfinite(r["time_mean_s"]) for r in out["rows"])
    assert "Floor (perfect camera, constant:1)" in (tmp_path / "oracle.md").read_text()
    # the pulses start at the first decision from 2.5 s on: decision 13 of 0.2 s
    period = load_config().policy.decision_period
    k0 = pulse_start(period)
    assert (k0 - 1) * period < PULSE_AT_S <= k0 * period
    assert [p["policy"] for p in out["pulses"]][:3] == [
        f"pulse:{k0},1,0.1",
        f"pulse:{k0},2,0.1",
        f"pulse:{k0},3,0.1",
    ]


def test_pulse_slows_for_its_decisions_only(cfg, hallway):
    from research.oracle import pulse_fixes

    p = parse_policy("pulse:2,3,0.2", cfg.policy, KINDS)
    assert [p(Features(3.0, 0.0, -8.0)) for _ in range(7)] == [1.0, 1.0, 0.2, 0.2, 0.2, 1.0, 1.0]
    r = run_episode(cfg, hallway, parse_policy("pulse:2,3,0.2", cfg.policy, KINDS), 1, record=True)
    v = r.trace["v"]
    k = cfg.decision_ticks
    assert np.all(v[: 2 * k] == 1.0) and np.all(v[2 * k : 5 * k] == 0.2) and v[5 * k] == 1.0
    # the first decision starts at rest, where every frame fuses landmarks
    assert pulse_fixes("pulse:0,0,0.2", 1, 1)["fix_rate"] == 1.0
    # from 1 m/s half a second slow is too short to slow down enough to see; a second is not
    # (decisions of 0.5 s from 2.5 s in)
    half = ["policy.decision_period=0.5"]
    assert pulse_fixes("pulse:5,1,0.1", 5, 1, half)["fix_rate"] == 0.0
    assert pulse_fixes("pulse:5,2,0.1", 5, 1, half)["fix_rate"] >= 0.8
    for bad in ("pulse:1,2", "pulse:-1,2,0.2", "pulse:1,2,0", "pulse:1.5,2,0.2"):
        with pytest.raises(PolicyError, match="K,N,LOW"):
            parse_policy(bad, cfg.policy, KINDS)
