import pytest

from blurnav.trainer.config import ConfigError, load_config


def _write(tmp_path, text):
    p = tmp_path / "c.toml"
    p.write_text(text)
    return p


def _default_text():
    from blurnav.trainer.config import DEFAULT_CONFIG

    return DEFAULT_CONFIG.read_text()


def test_default_config_loads(cfg):
    assert cfg.policy.actions == (0.1, 0.2, 0.3, 0.4, 1.0)
    assert cfg.blur.s2 == pytest.approx(24.1437)


@pytest.mark.parametrize(
    "edit,msg",
    [
        (lambda t: t.replace("dual_high = 1.0", "dual_high = -1.0"), r"dual_high: must be >= 0.0"),
        (lambda t: t.replace("actions = [0.1,", "actions = [-0.1,"), r"actions\[0\]: must be >= 0"),
        (lambda t: t.replace("[blur]", "[blur]\nfoo = 1"), r"unknown key 'foo'"),
        (lambda t: t.replace("substeps = 10", "substeps = 2.5"), r"must be an integer"),
        (lambda t: t.replace("dt = 0.1 ", "dt = 'fast' "), r"must be a number"),
        (lambda t: t.replace("s4 = 0.0002", ""), r"missing key 's4'"),
        (lambda t: t + "\n[bogus]\nx = 1\n", r"unknown section \[bogus\]"),
        (lambda t: t.replace("[world]", "[world"), r"not valid TOML"),
        (lambda t: t.replace("dual_low = 0.1", "dual_low = nan"), r"must be >= 0.001|finite"),
    ],
)
def test_malformed_configs_are_refused_with_one_line(tmp_path, edit, msg):
    with pytest.raises(ConfigError, match=msg) as e:
        load_config(_write(tmp_path, edit(_default_text())))
    assert "\n" not in str(e.value)


def test_missing_config_file(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "nope.toml")


def test_overrides():
    c = load_config(overrides=["world.landmark_density=10", "policy.actions=[0.2, 1.0]"])
    assert c.world.landmark_density == 10.0 and c.policy.actions == (0.2, 1.0)
    for bad, msg in [
        ("world.nope=1", "unknown key"),
        ("nosuch.x=1", "no section"),
        ("world.dt", "section.key=value"),
        ("world.dt=[", "not a TOML value$"),
        ("learning.lost=discounted", "quoted in TOML: 'learning.lost=\"discounted\"' in a shell"),
        ("world.dt=-1", "must be >= 0.001"),
        ('learning.goal_distance="crow"', "goal_distance must be one of waypoint, path"),
        ("learning.goal_distance=1", "must be a string"),
        ("learning.room=1", "must be true or false"),
        ('learning.lost="never"', "lost must be one of timeout, discounted"),
    ]:
        with pytest.raises(ConfigError, match=msg):
            load_config(overrides=[bad])


def test_action_above_wheel_limit_refused():
    with pytest.raises(ConfigError, match="max_wheel_speed"):
        load_config(overrides=["policy.actions=[0.1, 5.0]"])


def test_cache_names_ignore_added_keys_only_while_switched_off():
    from blurnav.trainer.config import ADDED_OFF

    off = load_config(overrides=["filter.recover_frames=0"])
    ((switch, value, keys),) = [entry[1:] for entry in ADDED_OFF if entry[0] == "filter"]
    assert off.filter.recover_frames == value == 0
    assert not {switch, *keys} & set(off.cache_raw["filter"]), "switched off: left out"
    assert set(off.raw["filter"]) >= {switch, *keys}, "raw keeps them (policy artifacts)"
    on = load_config(overrides=["filter.recover_frames=10"])
    assert on.cache_raw["filter"]["recover_frames"] == 10
    assert on.cache_raw["filter"]["recover_std_xy"] == on.filter.recover_std_xy
    assert off.raw["filter"]["recover_frames"] == 0, "cache_raw copies, it does not mutate raw"


def test_paper_config_is_the_default_with_only_the_nine_switches_changed():
    from blurnav.trainer.config import DEFAULT_CONFIG

    paper = load_config(DEFAULT_CONFIG.parent / "paper.toml")
    shipped = load_config()
    changed = {
        (s, k) for s, tab in shipped.raw.items() for k, v in tab.items() if paper.raw[s][k] != v
    }
    assert changed == {
        ("world", "stop_refire_s"),
        ("filter", "recover_frames"),
        ("policy", "decision_period"),
        ("learning", "discount_period"),
        ("learning", "rbf_counts"),
        ("learning", "rbf_width"),
        ("learning", "average_last"),
        ("learning", "traces"),
        ("learning", "h_range"),
    }
    assert paper.filter.recover_frames == 0 and paper.learning.average_last == 0
    assert paper.learning.rbf_width == 1.0 and paper.world.stop_refire_s == 0.0
    assert paper.learning.traces == "replacing" and paper.learning.h_range == (-16.0, -2.0)
    assert paper.policy.decision_period == 0.5 and paper.learning.rbf_counts == (10, 3, 4)
    assert paper.learning_per_decision == paper.learning  # gamma and lambda per decision
    # the results cached before the switches existed (the reproduction, the ablation) keep
    # their names under the paper's config: the switched-off keys are not in the name
    assert "stop_refire_s" not in paper.cache_raw["world"]
    assert "recover_frames" not in paper.cache_raw["filter"]
    assert "average_last" not in paper.cache_raw["learning"]
    assert "traces" not in paper.cache_raw["learning"], "replacing: the only kind before the key"
    assert "discount_period" not in paper.cache_raw["learning"]
    assert "goal_distance" not in paper.cache_raw["learning"], "waypoint: eq. 7, as before it"
    assert "room" not in paper.cache_raw["learning"], "false: eq. 9's h, as before it"
    assert "lost" not in paper.cache_raw["learning"], "timeout: the only penalty before the key"


def test_base_config_is_read_first_and_overlaid(tmp_path):
    (tmp_path / "base.toml").write_text(_default_text())
    p = _write(tmp_path, 'base = "base.toml"\n[world]\nlandmark_density = 10.0\n')
    c = load_config(p, ["world.dt=0.1"])
    assert c.world.landmark_density == 10.0
    assert c.world.dt == 0.1 and c.blur.s2 == load_config().blur.s2


@pytest.mark.parametrize(
    "text,msg",
    [
        ('base = "base.toml"\n[world]\nlandmark_dens = 10.0\n', r"unknown key 'landmark_dens'"),
        ('base = "base.toml"\n[bogus]\nx = 1\n', r"\[bogus\] is not a section"),
        ('base = "missing.toml"\n', r"not found"),
        ('base = "c.toml"\n', r"includes itself"),
        ("base = 3\n", r"base must be a file name"),
    ],
)
def test_bad_base_config_is_refused(tmp_path, text, msg):
    (tmp_path / "base.toml").write_text(_default_text())
    with pytest.raises(ConfigError, match=msg) as e:
        load_config(_write(tmp_path, text))
    assert "\n" not in str(e.value)


def test_base_cycle_is_refused(tmp_path):
    (tmp_path / "a.toml").write_text('base = "b.toml"\n')
    (tmp_path / "b.toml").write_text('base = "a.toml"\n')
    with pytest.raises(ConfigError, match="includes itself"):
        load_config(tmp_path / "a.toml")
