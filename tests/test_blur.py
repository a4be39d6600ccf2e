import math

import pytest

from blurnav.sim.blur import detection_probability

# eq. 13 with the paper's parameters, evaluated by hand in shared/paper-notes.md
PAPER_VALUES = [
    (0.1, 0.959),
    (0.2, 0.643),
    (0.25, 0.349),
    (0.3, 0.138),
    (0.4, 0.014),
    (1.0, 0.0002),
]


@pytest.mark.parametrize("v,p", PAPER_VALUES)
def test_eq13_values(cfg, v, p):
    assert detection_probability(v, cfg.blur) == pytest.approx(p, abs=5e-4)


def test_eq13_closed_form_and_clamp(cfg):
    b = cfg.blur
    for v in (0.05, 0.15, 0.22, 0.35, 0.6):
        raw = b.s1 * (1 - 1 / (1 + math.exp(-b.s2 * v + b.s3))) + b.s4
        assert detection_probability(v, b) == pytest.approx(raw, rel=1e-12)
    # unclamped p(z|0) = 1.0025 > 1
    assert b.s1 * (1 - 1 / (1 + math.exp(b.s3))) + b.s4 > 1.0
    assert detection_probability(0.0, b) == 1.0
    assert detection_probability(1e6, b) == pytest.approx(b.s4)


def test_eq13_monotone(cfg):
    ps = [detection_probability(0.01 * k, cfg.blur) for k in range(200)]
    assert all(a >= b for a, b in zip(ps, ps[1:], strict=False))


@pytest.mark.parametrize("v", [-0.1, math.nan, math.inf])
def test_eq13_rejects_bad_speed(cfg, v):
    with pytest.raises(ValueError, match="camera speed"):
        detection_probability(v, cfg.blur)
