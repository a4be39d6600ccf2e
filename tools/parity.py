"""Replay recorded sensor logs through the C filter and filterpy; report the worst differences.

`python -m tools.parity` prints, for each kept trace and each C build, the worst relative
difference over all ticks in state, covariance and entropy (the README quotes it);
tests/test_c_ukf.py asserts the bounds.
"""

import json
import math
from pathlib import Path

import numpy as np

from blurnav.runtime_py.c_core import ukf_params
from blurnav.runtime_py.features import pose_entropy
from blurnav.runtime_py.ukf import PoseUKF

__all__ = ["TRACES", "c_filter", "replay_both", "worst_differences"]

DATA = Path(__file__).resolve().parent.parent / "tests" / "data"
TRACES = ["trace_hallway_dual.json", "trace_hallway_fast.json"]


def c_filter(mod, cfg, x0, P0):
    """A nav_ukf_t of the cffi module `mod`, initialized from the config."""
    p = ukf_params(mod, cfg.filter, cfg.robot.wheel_base)
    u = mod.ffi.new("nav_ukf_t *")
    if mod.lib.nav_ukf_init(u, p, list(x0), list(np.ravel(P0))) != mod.lib.NAV_OK:
        raise ValueError("nav_ukf_init failed")
    return u


def replay_both(mod, cfg, trace):
    """Per tick: (x, P, h) of the C filter and of filterpy, and the landmarks each fused."""
    py = PoseUKF(cfg.filter, cfg.robot.wheel_base, trace["x0"], trace["P0"])
    c = c_filter(mod, cfg, trace["x0"], trace["P0"])
    h = mod.ffi.new("double *" if "double" in mod.__name__ else "float *")
    out = []
    for tick in trace["ticks"]:
        dl, dr = tick["odometry"]
        rows = np.array(tick["rows"]).reshape(-1, 4)
        py.predict(dl, dr)
        py.update(rows)
        mod.lib.nav_ukf_predict(c, dl, dr)
        mod.lib.nav_ukf_update(
            c, mod.ffi.new("nav_obs_t[]", [tuple(r) for r in rows] or 1), len(rows)
        )
        mod.lib.nav_ukf_entropy(c, h)
        out.append(
            (
                np.array(list(c.x)),
                np.array(list(c.P)).reshape(3, 3),
                h[0],
                py.x.copy(),
                py.P.copy(),
                pose_entropy(py.P),
                (c.last_fused, py.last_fused),
            )
        )
    return out


def _rel(a, b) -> float:
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / max(np.linalg.norm(b), 1e-300))


def worst_differences(mod, cfg, trace) -> dict:
    """Worst relative difference over the ticks: state (heading wrapped), covariance, entropy."""
    w = {"x": 0.0, "P": 0.0, "h": 0.0, "fused_equal": True}
    for cx, cP, ch, px, pP, ph, (cf, pf) in replay_both(mod, cfg, trace):
        dx = cx - px
        dx[2] = (dx[2] + math.pi) % (2 * math.pi) - math.pi
        w["x"] = max(w["x"], float(np.linalg.norm(dx) / np.linalg.norm(px)))
        w["P"] = max(w["P"], _rel(cP, pP))
        w["h"] = max(w["h"], abs(ch - ph) / abs(ph))
        w["fused_equal"] &= cf == pf
    return w


def main() -> int:
    import tempfile

    from blurnav.runtime_py.cbuild import build_ukf_module
    from blurnav.trainer.config import load_config

    cfg = load_config()
    with tempfile.TemporaryDirectory() as d:
        for double in (True, False):
            mod = build_ukf_module(Path(d) / str(double), double)
            for name in TRACES:
                w = worst_differences(mod, cfg, json.loads((DATA / name).read_text()))
                print(
                    f"{'double' if double else 'float '} {name}: worst relative difference "
                    f"x {w['x']:.1e}, P {w['P']:.1e}, h {w['h']:.1e}; "
                    f"same landmarks fused: {w['fused_equal']}"
                )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
