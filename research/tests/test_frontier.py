import pytest

from blurnav.runtime_py.features import Features
from blurnav.runtime_py.policies import PolicyError, parse_policy
from research.frontier import KINDS, discounted_return


def test_hand_policy_of_the_frontier_probe(cfg):
    p = parse_policy("hand:-6,0.2,1,0.6,0.4", cfg.policy, KINDS)
    assert p(Features(3.0, 0.0, -5.0)) == 0.2  # uncertain: localize
    assert p(Features(0.5, 0.0, -12.0)) == 0.4  # near the waypoint: brake
    assert p(Features(3.0, 0.0, -12.0)) == 1.0
    with pytest.raises(PolicyError, match="five numbers"):
        parse_policy("hand:-6,0.2", cfg.policy, KINDS)


def test_turn_and_tier_policies_of_the_frontier_probe(cfg):
    turn = parse_policy("turn:-6,0.2,1,0.5,0.4", cfg.policy, KINDS)
    assert turn(Features(3.0, 0.0, -5.0)) == 0.2  # uncertain: localize, whatever the heading
    assert turn(Features(3.0, -0.8, -12.0)) == 0.4  # turning toward the goal
    assert turn(Features(3.0, 0.2, -12.0)) == 1.0
    tier = parse_policy("tier:-7,-5,0.2,0.4,0.5", cfg.policy, KINDS)
    assert [tier(Features(4.0, 0.0, h)) for h in (-8.0, -6.0, -4.0)] == [1.0, 0.4, 0.2]
    # 2 m nearer the goal the thresholds are 1 nat higher: -6, -4
    assert [tier(Features(2.0, 0.0, h)) for h in (-6.5, -5.0, -3.5)] == [1.0, 0.4, 0.2]
    for bad, msg in (
        ("tier:-5,-7,0.2,0.4,0", "below"),
        ("tier:-7,-5,0.2,0.4", "5 finite numbers"),
        ("turn:-6,0.2,1,nan,0.4", "5 finite numbers"),
    ):
        with pytest.raises(PolicyError, match=msg):
            parse_policy(bad, cfg.policy, KINDS)


def test_discounted_return_sums_eq11_per_decision():
    g = 0.9
    # 2.0 s at 0.5 s per decision: three decisions at -0.5, the fourth reaches the goal
    want = -0.5 * (1 + g + g**2) + 100 * g**3
    assert discounted_return(2.0, g, 0.5, 100.0) == pytest.approx(want)
    assert discounted_return(1.8, g, 0.5, 100.0) == pytest.approx(want)  # part of a decision
    assert discounted_return(0.3, g, 0.5, 100.0) == pytest.approx(100.0)


def test_speed_by_entropy_bands_a_constant_policy():
    import math

    from research.frontier import H_BANDS, speed_by_entropy

    fast = speed_by_entropy("constant:1.0", 1, 1)
    slow = speed_by_entropy("constant:0.4", 1, 1)
    assert len(fast) == len(slow) == len(H_BANDS) - 1
    assert all(x == 1.0 for x in fast if not math.isnan(x)) and not all(map(math.isnan, fast))
    assert all(x == 0.0 for x in slow if not math.isnan(x)) and not all(map(math.isnan, slow))
