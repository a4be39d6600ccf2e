"""The motion-blur observation model of eq. 13."""

import math

from blurnav.sim.params import BlurParams

__all__ = ["detection_probability"]


def detection_probability(speed: float, blur: BlurParams) -> float:
    """Probability that a landmark in view is detected when the camera moves at `speed` (m/s).

    Eq. 13, p(z|v) = s1 * (1 - 1/(1 + exp(-s2 v + s3))) + s4, clamped to [0, 1]
    (unclamped, p(z|0) = 1.0025 with the paper's parameters).
    """
    if not math.isfinite(speed) or speed < 0.0:
        raise ValueError(f"camera speed must be finite and >= 0, got {speed!r}")
    x = -blur.s2 * speed + blur.s3
    # 1 - 1/(1+e^x) = 1/(1+e^-x), the logistic of x; this form cannot overflow for x >> 0
    logistic = 1.0 / (1.0 + math.exp(-x)) if x >= -700.0 else 0.0
    p = blur.s1 * logistic + blur.s4
    return min(1.0, max(0.0, p))
