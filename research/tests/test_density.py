import json

import pytest

import research.density as density


def _argv(repro, out, *extra):
    argv = ["--reproduction", str(repro), "--policies", "2", "--episodes", "2"]
    argv += ["--train-episodes", "1", "--constants", "1", "--thresholds", "-10"]
    return [*argv, "--workers", "1", "--out", str(out), *extra]


def test_density_sets_the_reproductions_policies_beside_each_densitys_baselines(
    tmp_path, tiny_reproduction, capsys
):
    r = tiny_reproduction
    out = tmp_path / "density"
    assert density.main(_argv(r.out, out)) == 0
    doc = json.loads((out / "density.json").read_text())
    assert [doc[c]["density"] for c in density.DENSITY_CELLS] == [10, 40, 70]
    # at 40 /m² the policies and the baselines are the reproduction's Fig. 7a/7c row
    fig7, h = r.tables["fig7"], doc["hallway"]
    assert h["learned at 40 /m²"]["time_mean_s"] == pytest.approx(fig7["learned"]["time_mean_s"])
    assert h["best_dual"]["time_mean_s"] == pytest.approx(fig7["best_dual"]["time_mean_s"])
    assert "learned at the test density" not in h
    # at 10 /m² both kinds are Table 1's
    t1, d10 = r.tables["table1"]["density10"], doc["density10"]
    for kind, key in (
        ("learned at 40 /m²", "learned_at_8m_40"),
        ("learned at the test density", "learned_at_test"),
    ):
        assert d10[kind]["time_mean_s"] == pytest.approx(t1[key]["time_mean_s"])
        assert d10[kind]["to_best_dual"] == pytest.approx(
            t1[key]["time_mean_s"] / d10["best_dual"]["time_mean_s"]
        )
    assert (out / "sweep_density10.md").read_text().startswith("# Sweep on `hallway`")
    assert not (out / "sweep_density10").exists(), "the full sweeps go to the cache"
    md = (out / "density.md").read_text()
    assert md.count("| 10 /m², ") == 2 and md.count("| 40 /m², ") == 1


def test_density_needs_the_reproduction(tmp_path, capsys):
    with pytest.raises(SystemExit, match="run `make reproduce-shipped`"):
        density.main(_argv(tmp_path / "none", tmp_path / "out"))
    assert not (tmp_path / "out").exists(), "no sweep before every file is there"
