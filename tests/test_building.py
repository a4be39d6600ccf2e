"""The main job's chain for a building: runs averaged (resumed after an interruption to the same
bytes), compression on the families learned over into two cluster sets with h against the room,
and `blurnav check` on a user's worlds. Small budgets: the properties, not the figures."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from blurnav.runtime_py.policies import PolicyError
from blurnav.runtime_py.policies.clusters import ClusterPolicy
from blurnav.runtime_py.policies.learned import LearnedPolicy
from blurnav.sim.generator import load_family
from blurnav.trainer.cli import main
from blurnav.trainer.compress import compress
from blurnav.trainer.config import load_config
from blurnav.trainer.train import episode_seed, train_runs
from blurnav.trainer.worlds import policy_worlds

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "configs" / "building.toml"


@pytest.fixture(scope="module")
def building_cfg():
    return load_config(CONFIG, ["learning.episodes=6", "learning.average_last=3"])


@pytest.fixture(scope="module")
def families():
    return (load_family("building"), load_family("grounds"))


@pytest.fixture(scope="module")
def mean_policy(tmp_path_factory, building_cfg, families):
    d = tmp_path_factory.mktemp("runs")
    train_runs(building_cfg, families, 6, 1, 2, d / "p.json", d / "runs", workers=2, runtime="c")
    return d / "p.json"


def test_runs_average_to_one_policy_that_names_its_worlds_and_ranges(mean_policy, families):
    doc = json.loads(mean_policy.read_text())
    assert doc["seeds"] == [1, 2] and len(doc["averaged_runs"]) == 2
    runs = [
        json.loads((mean_policy.parent / "runs" / f"seed-{s}.json").read_text()) for s in (1, 2)
    ]
    assert np.allclose(doc["weights"], np.mean([r["weights"] for r in runs], axis=0))
    assert doc["rbf"]["last_leg"] is True and doc["rbf"]["room"] is True
    worlds, which = policy_worlds(mean_policy)
    assert worlds == families and "building+grounds" in which
    for name in ("d", "phi", "h"):  # the union of the runs' ranges
        lo, hi = doc["seen"][name]
        assert lo == min(r["seen"][name][0] for r in runs)
        assert hi == max(r["seen"][name][1] for r in runs)
    assert LearnedPolicy.load(mean_policy).seen["d"] == tuple(doc["seen"]["d"])


def test_an_interrupted_run_of_the_runs_resumes_to_the_same_bytes(
    tmp_path, building_cfg, families, mean_policy
):
    """The second run is cut after its fourth episode (KeyboardInterrupt where an episode ends,
    as Ctrl-C would land); the same call again keeps the finished first run, resumes the second
    from its checkpoint, and writes the policy byte for byte as the uninterrupted call did."""
    import blurnav.trainer.train as tr

    real = tr.train

    def cut(cfg, scenario, episodes, seed, out, resume=False, **kw):
        def stop(k):
            if seed == 2 and k == 4 and not resume:
                raise KeyboardInterrupt

        return real(cfg, scenario, episodes, seed, out, resume, on_episode=stop, **kw)

    tr.train = cut
    try:
        with pytest.raises(KeyboardInterrupt):
            train_runs(
                building_cfg, families, 6, 1, 2, tmp_path / "p.json", tmp_path / "runs", runtime="c"
            )
        assert (tmp_path / "runs" / "seed-1.json").is_file()
        assert (tmp_path / "runs" / "seed-2.json.ckpt").is_file()
        assert not (tmp_path / "p.json").exists()
        train_runs(
            building_cfg, families, 6, 1, 2, tmp_path / "p.json", tmp_path / "runs", runtime="c"
        )
    finally:
        tr.train = real
    assert (tmp_path / "p.json").read_bytes() == mean_policy.read_bytes()


def test_a_finished_run_is_not_averaged_with_one_learned_under_other_kernel_variables(
    tmp_path, building_cfg, families, mean_policy, monkeypatch
):
    """The runs' folder with its second run to learn again: a process with another
    OPENBLAS_CORETYPE is refused, nothing in the folder touched; with the first variables the
    same call learns it and writes the policy the uninterrupted call did."""
    runs = tmp_path / "runs"
    shutil.copytree(mean_policy.parent / "runs", runs)
    (runs / "seed-2.json").unlink()
    before = {p.name: p.read_bytes() for p in runs.iterdir()}
    with monkeypatch.context() as m:
        m.setenv("OPENBLAS_CORETYPE", "SkylakeX")
        with pytest.raises(PolicyError, match="its finished run was learned under the kernel"):
            train_runs(building_cfg, families, 6, 1, 2, tmp_path / "p.json", runs, runtime="c")
    assert {p.name: p.read_bytes() for p in runs.iterdir()} == before
    assert not (tmp_path / "p.json").exists()
    train_runs(building_cfg, families, 6, 1, 2, tmp_path / "p.json", runs, runtime="c")
    assert (tmp_path / "p.json").read_bytes() == mean_policy.read_bytes()


@pytest.fixture(scope="module")
def clusters(tmp_path_factory, building_cfg, families, mean_policy):
    d = tmp_path_factory.mktemp("clusters")
    doc, _ = compress(
        building_cfg, families, mean_policy, d / "c.json", d / "c.h", "test", 4,
        validation_seed=1001, validation_episodes=2, runtime="c", max_clusters=2, workers=2,
    )  # fmt: skip
    return d, doc


def test_compression_keeps_a_set_per_leg_kind_the_room_and_the_learned_ranges(clusters):
    d, doc = clusters
    k, last = len(doc["velocities"]), doc["last_count"]
    assert 1 <= last < k and doc["room"] is True
    assert doc["worlds"].startswith("family:building+grounds:")
    policy = ClusterPolicy.load(d / "c.json")
    assert policy.last_count == last and policy.room
    assert policy.lo.tolist() == [0.0, np.float32(-np.pi), -13.5]
    assert policy.hi.tolist() == [9.0, np.float32(np.pi), -4.5]
    text = (d / "c.h").read_text()
    assert ".features = NAV_POLICY_F_LAST | NAV_POLICY_F_ROOM," in text
    assert f"#define NAV_POLICY_LAST_CLUSTERS {last}u" in text


def test_compression_refuses_a_last_leg_policy_on_worlds_without_corners(
    tmp_path, building_cfg, mean_policy
):
    from blurnav.runtime_py.policies import PolicyError
    from blurnav.sim.scenario import load_scenario

    with pytest.raises(PolicyError, match="worlds with turns"):
        compress(
            building_cfg, load_scenario("hallway"), mean_policy, tmp_path / "c.json", None, "x",
            3, validation_episodes=2, runtime="c", max_clusters=2,
        )  # fmt: skip
    assert list(tmp_path.iterdir()) == []


def test_evaluation_worlds_are_none_the_policy_learned_on(mean_policy):
    doc = json.loads(mean_policy.read_text())
    learned = {episode_seed(s, k) for s in doc["seeds"] for k in range(doc["episodes"])}
    assert not learned & set(range(5001, 5101))


def test_check_prints_a_table_and_a_verdict_on_the_users_worlds(tmp_path, capsys, clusters):
    d, _ = clusters
    scenario = tmp_path / "corridor.toml"
    scenario.write_text((ROOT / "configs" / "scenarios" / "hallway_2m.toml").read_text())
    argv = ["check", "--clusters", str(d / "c.json"), "--scenario", str(scenario),
            "--episodes", "3", "--cache", str(tmp_path / "kept"),
            "--out", str(tmp_path / "out")]  # fmt: skip
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "best dual" in out and "verdict: " in out
    res = json.loads((tmp_path / "out" / "check.json").read_text())
    rows = res["groups"][0]["verdicts"][f"clusters:{d / 'c.json'}"]["rows"]
    assert [r["set"] for r in rows] == ["hallway_2m"] and rows[0]["episodes"] == 3
    assert rows[0]["dual"]["spec"].startswith("dual:")
    # the seeds a policy was compressed on are refused as a check's worlds
    assert main([*argv[:-2], "--seed", "1", "--out", str(tmp_path / "o2")]) == 2
    assert "compression samples" in capsys.readouterr().err


def test_check_refuses_two_sets_of_one_name_before_any_episode(tmp_path, capsys, clusters):
    """Each set is reported, kept and compared by its name: two files named alike (two worlds
    written from one map with the same --name) are refused in one line naming both files."""
    d, _ = clusters
    text = (ROOT / "configs" / "scenarios" / "hallway_2m.toml").read_text()
    (tmp_path / "a.toml").write_text(text)
    (tmp_path / "b.toml").write_text(text.replace("[[3.0, 0.0]]", "[[2.5, 0.0]]"))
    argv = ["check", "--clusters", str(d / "c.json"), "--episodes", "2", "--no-cache",
            "--scenario", str(tmp_path / "a.toml"), str(tmp_path / "b.toml")]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "are both named 'hallway_2m'" in err[0], err
    assert str(tmp_path / "a.toml") in err[0] and str(tmp_path / "b.toml") in err[0]
    assert main([*argv[:-1], str(tmp_path / "a.toml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"blurnav: error: check: {tmp_path / 'a.toml'} is given twice; each set once"]


def test_check_counts_a_renamed_copy_of_a_learned_family_as_learned_over(
    tmp_path, capsys, clusters
):
    """Held-out means worlds unlike those learned over, not a family of another name: a copy of
    configs/families/building.toml under the user's name is in the first group, a family of
    other worlds (narrower) in the held-out one."""
    d, _ = clusters
    text = (ROOT / "configs" / "families" / "building.toml").read_text()
    (tmp_path / "mine.toml").write_text(text.replace('name = "building"', 'name = "mine"'))
    narrow = text.replace('name = "building"', 'name = "narrower"')
    (tmp_path / "narrower.toml").write_text(
        narrow.replace("width = [1.0, 3.0]", "width = [1.0, 2.0]")
    )
    argv = ["check", "--clusters", str(d / "c.json"), "--episodes", "2", "--no-cache", "--json",
            "--family", str(tmp_path / "mine.toml"), str(tmp_path / "narrower.toml")]  # fmt: skip
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    groups = {g["title"]: [s["name"] for s in g["sets"]] for g in out["groups"]}
    assert groups == {
        "worlds like those it learned over, and scenarios": ["mine"],
        "held-out families (generalization: none learned over)": ["narrower"],
    }


@pytest.mark.parametrize("drives", [None, "cia402"])
def test_the_shipped_cluster_policy_runs_as_a_can_node_on_a_three_leg_world(drives):
    """The shipped policy (room and last-leg sets) behind the CAN protocol: the mission frames
    carry each leg's room (WAYPOINT.Room), the C node reads h against it and picks the cluster
    set of the leg; on a generated three-leg corridor it reaches the goal as the in-process run
    does (the link delays a command by up to a tick), with blurnav's motor frames and with CiA 402
    drives, and the node refuses nothing."""
    from blurnav.sim.generator import generate
    from blurnav.trainer.config import load_drives
    from blurnav.trainer.hil import run_hil_episode
    from blurnav.trainer.loop import run_episode

    cfg = load_config(CONFIG)
    world = generate(load_family("building"), 4)
    assert len(world.waypoints) == 3
    policy = ClusterPolicy.load(ROOT / "results" / "policy.clusters.json")
    assert policy.room and policy.last_count is not None
    kw = {} if drives is None else {"drives": load_drives()}
    r = run_hil_episode(cfg, world, policy, 5001, **kw)
    e = run_episode(cfg, world, policy, 5001, runtime="c")
    assert r.success and e.success
    assert abs(r.time_s - e.time_s) / e.time_s < 0.1, (r.time_s, e.time_s)
    refused = ("bad_crc", "repeated", "wrong_seq", "out_of_range", "runtime_refused")
    assert sum(r.link.controller[k] for k in refused) == 0, r.link.controller


def test_the_best_rule_is_one_run_on_every_episode_not_a_lucky_race_entrant():
    """A threshold dropped after the race's first episodes can have the lower mean there; the
    best rule is chosen among those run on all of them (else it pairs 100 episodes with 20)."""
    from blurnav.trainer.check import SetResult

    r = SetResult(
        "s",
        4,
        {"dual:-5": [9.0, 9.0, 9.0, 9.0], "dual:-6": [8.0, 8.0], "constant:1": [7.0, 7.0]},
        {},
        {},
        {},
    )
    assert r.best("dual") == "dual:-5"
    with pytest.raises(ValueError):
        r.best("constant")  # none ran every episode


def test_the_verdict_is_not_worth_it_unless_the_policy_is_never_behind_the_tuned_rule():
    """The office map's case: 1.343 x the tuned rule at p = 0.053 and 94 % of the goals
    against 100 % is no 'worth it'. Each reason on its own gives its own sentence; only a
    policy at or under the rule on every set, and faster than one threshold for all, is worth
    it."""
    from blurnav.trainer.check import plain_verdict

    def summary(ratio, p, success, rule_success=1.0, one_rule=None, slower=False):
        dual = {"spec": "dual:-9.4", "ratio": ratio, "p": p, "success": rule_success,
                "slower": slower}  # fmt: skip
        doc = {"rows": [{"set": "office", "success": success, "dual": dual}],
               "slower_than_dual_on": ["office"] if slower else [], "one_rule": None}  # fmt: skip
        if one_rule is not None:
            doc["one_rule"], doc["ratio_to_one_rule"] = "dual:-8", one_rule
        return doc

    office = plain_verdict(summary(1.343, 0.053, 0.94))
    assert office.startswith("not worth it here: it reaches fewer goals") and "94 %" in office
    behind = plain_verdict(summary(1.343, 0.053, 1.0))
    assert behind.startswith("not shown worth it here") and "1.343 x dual:-9.4" in behind
    assert plain_verdict(summary(1.2, 0.01, 1.0, slower=True)).startswith(
        "not worth it here: the tuned dual-mode rule is faster (office: dual:-9.4)"
    )
    assert plain_verdict(summary(0.99, 0.5, 0.99)).startswith("worth it")  # 1 % is noise
    assert plain_verdict(summary(0.99, 0.5, 1.0, one_rule=1.01)).startswith(
        "not worth it here: one threshold"
    )
    assert plain_verdict(summary(0.99, 0.5, 1.0, one_rule=0.97)) == (
        "worth it: never slower than the rule tuned per set, and faster than one threshold "
        "for all of them"
    )


def test_the_rule_tuned_apart_scores_each_half_with_the_other_halfs_best_threshold():
    """The in-sample best rule is the least of many noisy means on the very episodes it is
    compared on; the rule tuned apart is what a user tuning on other worlds would get: each half
    of the episodes is scored by the threshold best on the other half. A threshold lucky on one
    half only is then not credited with its luck there."""
    from blurnav.trainer.check import SetResult, verdict

    times = {
        "dual:-5": [5.0, 5.0, 9.0, 9.0],  # best on the first half only
        "dual:-6": [8.0, 8.0, 6.0, 6.0],  # best on the second half only
        "dual:-7": [6.0, 6.0, 6.5, 6.5],  # best over all (in sample)
        "dual:-8": [1.0, 1.0],  # dropped by the race: never a candidate
        "constant:1": [9.0, 9.0, 9.0, 9.0],
        "clusters:p": [6.0, 6.0, 6.5, 6.5],
    }
    r = SetResult("s", 4, times, {k: 1.0 for k in times}, {"clusters:p": None}, {})
    got, specs = r.tuned_apart()
    assert specs == ("dual:-5", "dual:-6")
    assert got == [8.0, 8.0, 9.0, 9.0]  # -6's first half, -5's second half
    assert r.best("dual") == "dual:-7"
    row = verdict([r], "clusters:p")["rows"][0]
    assert row["dual"]["ratio"] == pytest.approx(1.0)  # as fast as the in-sample best
    assert row["dual_apart"]["ratio"] == pytest.approx(12.5 / 17.0)  # faster than the fair rule
    assert row["dual_apart"]["specs"] == ["dual:-5", "dual:-6"]
    # another kind is tuned apart among its own specs only (the constant, best on neither half
    # of the duals, is the only one of its kind)
    assert r.tuned_apart("constant") == ([9.0] * 4, ("constant:1", "constant:1"))
