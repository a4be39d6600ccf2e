import pytest

from blurnav.runtime_py.features import Features
from blurnav.runtime_py.policies import PolicyError, parse_policy


def test_constant_and_dual(cfg):
    f_low, f_high = Features(3.0, 0.0, -12.0), Features(3.0, 0.0, -5.0)
    c = parse_policy("constant:0.4", cfg.policy)
    assert c(f_low) == c(f_high) == 0.4
    d = parse_policy("dual:-10", cfg.policy)
    assert d(f_low) == cfg.policy.dual_high and d(f_high) == cfg.policy.dual_low


@pytest.mark.parametrize(
    "spec,msg",
    [
        ("foo:1", "unknown policy kind"),
        ("constant", "KIND:ARG"),
        ("constant:", "KIND:ARG"),
        ("constant:fast", "not a number"),
        ("constant:-0.2", "positive"),
        ("constant:nan", "positive"),
        ("dual:inf", "finite"),
    ],
)
def test_bad_specs(cfg, spec, msg):
    with pytest.raises(PolicyError, match=msg):
        parse_policy(spec, cfg.policy)
