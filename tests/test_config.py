import pytest

from trainer.config import ConfigError, load_config


def _write(tmp_path, text):
    p = tmp_path / "c.toml"
    p.write_text(text)
    return p


def _default_text():
    from trainer.config import DEFAULT_CONFIG

    return DEFAULT_CONFIG.read_text()


def test_default_config_loads(cfg):
    assert cfg.policy.actions == (0.1, 0.2, 0.3, 0.4, 1.0)
    assert cfg.blur.s2 == pytest.approx(24.1437)


@pytest.mark.parametrize(
    "edit,msg",
    [
        (lambda t: t.replace("dual_high = 1.0", "dual_high = -1.0"), r"dual_high: must be > 0"),
        (lambda t: t.replace("actions = [0.1,", "actions = [-0.1,"), r"actions\[0\]: must be > 0"),
        (lambda t: t.replace("[blur]", "[blur]\nfoo = 1"), r"unknown key 'foo'"),
        (lambda t: t.replace("substeps = 10", "substeps = 2.5"), r"must be an integer"),
        (lambda t: t.replace("dt = 0.1 ", "dt = 'fast' "), r"must be a number"),
        (lambda t: t.replace("s4 = 0.0002", ""), r"missing key 's4'"),
        (lambda t: t + "\n[bogus]\nx = 1\n", r"unknown section \[bogus\]"),
        (lambda t: t.replace("[world]", "[world"), r"not valid TOML"),
        (lambda t: t.replace("dual_low = 0.1", "dual_low = nan"), r"must be > 0|finite"),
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
        ("world.dt=[", "not a TOML value"),
        ("world.dt=-1", "must be > 0"),
    ]:
        with pytest.raises(ConfigError, match=msg):
            load_config(overrides=[bad])


def test_action_above_wheel_limit_refused():
    with pytest.raises(ConfigError, match="max_wheel_speed"):
        load_config(overrides=["policy.actions=[0.1, 5.0]"])


def test_cache_names_ignore_added_keys_only_while_switched_off():
    from trainer.config import ADDED_OFF

    off = load_config(overrides=["filter.recover_frames=0"])
    switch, value, keys = ADDED_OFF["filter"]
    assert off.filter.recover_frames == value == 0
    assert not {switch, *keys} & set(off.cache_raw["filter"]), "switched off: left out"
    assert set(off.raw["filter"]) >= {switch, *keys}, "raw keeps them (policy artifacts)"
    on = load_config(overrides=["filter.recover_frames=10"])
    assert on.cache_raw["filter"]["recover_frames"] == 10
    assert on.cache_raw["filter"]["recover_std_xy"] == on.filter.recover_std_xy
    assert off.raw["filter"]["recover_frames"] == 0, "cache_raw copies, it does not mutate raw"
