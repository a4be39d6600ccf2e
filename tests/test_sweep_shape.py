"""The shape of Fig. 7a/7c on `hallway`, on fewer episodes than the README's 100-episode run."""

import re

import pytest

from blurnav.trainer.sweep import run_sweep


@pytest.mark.slow
def test_constant_and_dual_sweep_have_the_papers_shape(cfg, hallway):
    res = run_sweep(
        cfg,
        hallway,
        20,
        1000,
        (0.1, 0.2, 0.3, 0.4, 0.5, 0.7, 1.0),
        (-11.0, -10.0, -9.0),
        workers=2,
        runtime="c",  # the C core: episode times equal to the Python runtime's, five times faster
    )
    by = {r.policy: r for r in res["rows"]}
    t = [by[f"constant:{v:g}"].time_mean_s for v in (0.1, 0.2, 0.3, 0.4)]
    assert t == sorted(t, reverse=True), "faster helps up to 0.4 m/s"
    assert by["constant:0.4"].stops_mean < 0.2
    for v in ("0.5", "0.7", "1"):
        assert by[f"constant:{v}"].stops_mean >= 0.8, "robot gets lost and stopped"
    assert res["best_constant"].policy != "constant:0.1"
    assert res["dual_vs_constant"].significant and res["dual_vs_constant"].ratio < 1


def test_default_thresholds_step_evenly_and_name_themselves_exactly(cfg):
    """The sweep's thresholds: -14 .. -4 every THRESHOLD_STEP nats, and the spec a sweep row
    names (`dual:{t:g}`) parses back to the same threshold, so `blurnav eval --policy` of a
    row's name runs the rule the row measured."""
    from blurnav.runtime_py.policies import parse_policy
    from blurnav.trainer.sweep import DEFAULT_THRESHOLDS, THRESHOLD_STEP

    t = DEFAULT_THRESHOLDS
    assert t[0] == -14.0 and t[-1] == -4.0
    assert all(abs(b - a - THRESHOLD_STEP) < 1e-9 for a, b in zip(t, t[1:], strict=False))
    for h in t:
        spec = f"dual:{h:g}"
        assert re.fullmatch(r"dual:-\d+(\.\d)?", spec), spec  # -5.4, not -5.3999…
        assert parse_policy(spec, cfg.policy).h_thres == h
