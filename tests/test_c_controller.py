"""The C controller against blurnav.runtime_py.controller.steer on a grid covering every branch."""

import math
import shutil

import numpy as np
import pytest

from blurnav.runtime_py.c_core import controller_params
from blurnav.runtime_py.cbuild import build_ukf_module
from blurnav.runtime_py.controller import steer

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed")


@pytest.fixture(scope="module")
def mod(tmp_path_factory):
    return build_ukf_module(tmp_path_factory.mktemp("ctl"), double=True)


def _params(mod, cfg):
    return controller_params(mod, cfg.controller, cfg.geometry)


def test_c_steer_equals_python_on_a_grid(mod, cfg):
    p = _params(mod, cfg)
    out = mod.ffi.new("nav_wheel_cmd_t *")
    branches = set()
    phis = list(np.linspace(-math.pi, math.pi, 61)) + [math.pi / 2, -math.pi / 2, 0.0, -0.0, 1.5707]
    for phi in phis:
        for d in (0.0, 0.03, 0.05, 0.1, 0.25, 1.0, 8.0):
            for v in (*cfg.policy.actions, 0.0, 1.2):
                for final in (False, True):
                    want = steer(phi, d, v, final, cfg.controller, cfg.geometry)
                    assert mod.lib.nav_steer(p, phi, d, v, int(final), out) == mod.lib.NAV_OK
                    got = (out.v, out.omega, out.v_left, out.v_right)
                    exp = (want.v, want.omega, want.v_left, want.v_right)
                    assert np.allclose(got, exp, rtol=1e-12, atol=1e-15), (phi, d, v, final)
                    branches.add(
                        "hold" if want.v == want.omega == 0 else "turn" if want.v == 0 else "drive"
                    )
    assert branches == {"hold", "turn", "drive"}


def test_c_steer_rejects_bad_input(mod, cfg):
    p = _params(mod, cfg)
    out = mod.ffi.new("nav_wheel_cmd_t *", (9.0, 9.0, 9.0, 9.0))
    lib = mod.lib
    assert lib.nav_steer(p, math.nan, 1.0, 0.4, 0, out) == lib.NAV_E_NONFINITE
    assert lib.nav_steer(p, 0.1, math.inf, 0.4, 0, out) == lib.NAV_E_NONFINITE
    assert lib.nav_steer(p, 0.1, 1.0, -0.4, 0, out) == lib.NAV_E_ARG
    assert lib.nav_steer(mod.ffi.NULL, 0.1, 1.0, 0.4, 0, out) == lib.NAV_E_ARG
    assert (out.v, out.omega) == (9.0, 9.0), "output untouched on error"
