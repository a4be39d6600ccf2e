import json

import numpy as np
import pytest

import research.sensitivity as sens
from blurnav.trainer.config import load_config

ARGV = ["--noise", "1", "10", "--areas", "1", "0.25", "--policies", "2", "--episodes", "3"]
ARGV += ["--train-episodes", "3", "--constants", "0.5", "1", "--workers", "1"]


def test_excursions_count_the_frames_until_h_is_back_under_the_threshold():
    h = np.array([-9, -5, -4, -7, -8, -5, -9, -3, -3])
    # above -6: ticks 1-2 (back under at 3), tick 5 (back at 6); 7-8 still open at the end
    assert sens.excursions(h, -6.0) == [2, 1]
    assert sens.excursions(h, 0.0) == []
    assert sens.excursions(np.array([-1.0, -9.0]), -6.0) == [1]  # from the first frame on


def test_threshold_span_steps_over_the_entropy_seen_in_whole_nats():
    span = sens.threshold_span(-14.15, -2.96)
    assert span[0] == -15.0 and span[-1] == -2.0 and len(span) == 66
    assert sens.threshold_span(-7.0, -6.0) == [-7.0, -6.8, -6.6, -6.4, -6.2, -6.0]
    assert -5.4 in span  # the shipped config's best dual-mode threshold on the hallway


def test_a_cell_scales_the_filter_and_the_simulator_together():
    base = load_config()
    c = sens.Cell(base, 3.0, 0.25)
    cfg = load_config(None, c.overrides)
    assert cfg.world.range_std == pytest.approx(3 * base.world.range_std)
    assert cfg.filter.range_std == pytest.approx(3 * base.filter.range_std)
    assert cfg.world.bearing_std == pytest.approx(3 * base.world.bearing_std)
    assert cfg.filter.bearing_std == pytest.approx(3 * base.filter.bearing_std)
    assert cfg.filter.recover_std_xy == pytest.approx(3 * base.filter.recover_std_xy)
    area = cfg.robot.camera_depth * cfg.robot.camera_width
    assert area == pytest.approx(0.25 * base.robot.camera_depth * base.robot.camera_width)
    assert c.footprint_m2 == pytest.approx(area)
    ref = load_config(None, sens.Cell(base, 1.0, 1.0).overrides)
    assert ref.raw == base.raw  # the reference cell is the config itself


def test_sensitivity_maps_every_cell_and_reads_its_cache_on_a_rerun(tmp_path):
    out = tmp_path / "sens"
    assert sens.main([*ARGV, "--out", str(out)]) == 0
    doc = json.loads((out / "sensitivity.json").read_text())
    cells = {(c["noise"], c["area"]): c for c in doc["cells"]}
    assert set(cells) == {(1.0, 1.0), (1.0, 0.25), (10.0, 1.0), (10.0, 0.25)}
    assert cells[1.0, 1.0]["h_shift"] == 0.0
    for c in cells.values():
        dual = c["best_dual"]
        assert float(dual["policy"].split(":")[1]) in c["thresholds"]
        assert c["h_shift"] == float(dual["policy"].split(":")[1]) - float(
            cells[1.0, 1.0]["best_dual"]["policy"].split(":")[1]
        )
        le = c["learned"]
        assert le["policies"] == 2 and len(le["per_policy_s"]) == 2
        ratio = le["time_mean_s"] / dual["time_mean_s"]
        assert c["learned_vs"]["dual"]["ratio"] == pytest.approx(ratio)
    # the noisier sensor is less certain: its entropy sits higher at the same footprint
    assert cells[10.0, 1.0]["best_constant"]["h_p01"] > cells[1.0, 1.0]["best_constant"]["h_p01"]
    md = (out / "sensitivity.md").read_text()
    assert md.count("| 10 cm, 0.20 rad |") == 4 and (out / "sensitivity.png").stat().st_size > 0
    # the learned policies' grid follows the cell's shift
    runs = tmp_path / "sens" / "cache" / "runs"
    policies = sorted(p for p in runs.glob("policy-*.json") if ".eval" not in p.name)
    assert len(policies) == 4 * 2

    def refuse(*a, **k):
        raise AssertionError("trained or ran an episode again")

    orig = sens.train, sens.run_episode
    sens.train = sens.run_episode = refuse
    try:
        assert sens.main([*ARGV, "--out", str(out)]) == 0
    finally:
        sens.train, sens.run_episode = orig
    again = json.loads((out / "sensitivity.json").read_text())
    assert again == doc


def test_sensitivity_refuses_a_cell_the_config_cannot_hold(tmp_path, capsys):
    noisy = tmp_path / "noisy.toml"
    base = load_config().source
    noisy.write_text(f'base = "{base}"\n[world]\nrange_std = 0.5\n')
    with pytest.raises(SystemExit) as e:  # x3: 1.5 m, beyond the 1 m range_std allows
        sens.main(["--config", str(noisy), "--noise", "1", "3", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert e.value.code == 2 and "noise x3" in err and "range_std" in err, err


def test_sensitivity_refuses_bad_arguments_before_running(tmp_path, capsys):
    for extra, msg in (
        (["--policies", "1"], "at least 2"),
        (["--noise", "3"], "must include 1"),
        (["--noise", "1", "nan"], "scales in"),
        (["--constants", "0.5"], "fastest action"),
    ):
        with pytest.raises(SystemExit) as e:
            sens.main([*extra, "--out", str(tmp_path)])
        assert e.value.code == 2 and msg in capsys.readouterr().err
