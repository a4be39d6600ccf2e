"""`--runtime c`: the whole loop on the C core gives the Python runtime's results (double build)."""

import json
import shutil

import numpy as np
import pytest

from blurnav.trainer.cli import main
from blurnav.trainer.train import train

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed")


def _eval(capsys, runtime):
    argv = ["eval", "--policy", "dual:-10", "--episodes", "4", "--seed", "3", "--json"]
    assert main([*argv, "--runtime", runtime]) == 0
    return json.loads(capsys.readouterr().out)


def test_eval_on_the_c_core_equals_python(capsys):
    py, c = _eval(capsys, "py"), _eval(capsys, "c")
    assert c["times_s"] == py["times_s"] and c["success_rate"] == py["success_rate"]


def test_training_on_the_c_core_equals_python(tmp_path, cfg, hallway):
    a = train(cfg, hallway, 3, 5, tmp_path / "py.json")
    b = train(cfg, hallway, 3, 5, tmp_path / "c.json", runtime="c")
    assert a["curve"] == b["curve"]
    assert np.allclose(a["weights"], b["weights"], rtol=1e-9, atol=1e-9)
    assert b["runtime"] == "c"


def test_c_core_refuses_bad_sensor_values_like_python(cfg, hallway):
    from blurnav.runtime_py.ukf import SensorError
    from blurnav.trainer.loop import make_navigator

    nav = make_navigator(cfg, hallway, None, runtime="c")
    with pytest.raises(SensorError, match="NAV_E_NONFINITE"):
        nav.observe(float("nan"), 0.0, np.empty((0, 4)))
    with pytest.raises(SensorError, match="NAV_E_RANGE"):
        nav.observe(5.0, 5.0, np.empty((0, 4)))
