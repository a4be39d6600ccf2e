import math

import numpy as np
import pytest

from blurnav.runtime_py.policies import PolicyError, parse_policy
from blurnav.runtime_py.policies.clusters import ClusterPolicy
from blurnav.trainer import compress as compress_mod
from blurnav.trainer.config import load_config
from blurnav.trainer.train import train


def compress(*args, **kw):
    """compress with few validation worlds and candidates, on the C core as `make compress`
    runs it: these tests check what it writes."""
    kw.setdefault("validation_episodes", 2)
    kw.setdefault("runtime", "c")
    kw.setdefault("max_clusters", 3)
    return compress_mod.compress(*args, **kw)


@pytest.fixture(scope="module")
def learned(tmp_path_factory, hallway):
    p = tmp_path_factory.mktemp("c") / "p.json"
    train(load_config(), hallway, 2, 1, p)
    return p


def test_compress_writes_policy_and_header_and_the_policy_runs(tmp_path, learned, cfg, hallway):
    out, header = tmp_path / "c.json", tmp_path / "h" / "nav_policy_data.h"
    doc, (X, v, labels) = compress(cfg, hallway, learned, out, header, "blurnav compress", 3)
    assert len(X) == len(v) == len(labels) == doc["samples"]
    pol = parse_policy(f"clusters:{out}", cfg.policy)
    assert isinstance(pol, ClusterPolicy) and len(pol.velocities) == len(doc["counts"])
    assert sum(doc["counts"]) == doc["samples"]
    assert "DO NOT EDIT" in header.read_text() and doc["sha256"] in header.read_text()
    again, _ = compress(cfg, hallway, learned, tmp_path / "d.json", tmp_path / "h2.h", "x", 3)
    assert again["means"] == doc["means"], "same inputs, same clusters"


def test_compress_refuses_a_file_that_is_not_a_learned_policy(tmp_path, cfg, hallway):
    fixture = __import__("pathlib").Path(__file__).parent / "data" / "clusters_fixture.json"
    with pytest.raises(PolicyError, match="expected 'blurnav-learned-policy'"):
        compress(cfg, hallway, fixture, tmp_path / "c.json", None, "x", 2)


def test_blurnav_compress_refuses_a_cluster_policy_before_it_says_it_samples(tmp_path, capsys):
    from blurnav.trainer.cli import main

    fixture = __import__("pathlib").Path(__file__).parent / "data" / "clusters_fixture.json"
    assert main(["compress", "--policy", str(fixture), "--out", str(tmp_path / "c.json")]) == 2
    out, err = capsys.readouterr()
    assert out == "" and "expected 'blurnav-learned-policy'" in err
    assert list(tmp_path.iterdir()) == []


def test_compress_refuses_too_few_samples(tmp_path, learned, cfg, hallway):
    with pytest.raises(PolicyError, match="need at least"):
        compress(cfg, hallway, learned, tmp_path / "c.json", None, "x", episodes=0)


def test_unwritable_header_path_is_an_error_and_leaves_nothing(tmp_path, learned, cfg, hallway):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(OSError):
        compress(cfg, hallway, learned, tmp_path / "c.json", blocker / "h.h", "x", 2)
    assert not (blocker.parent / "h.h").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"], "nothing written"


def test_compress_never_writes_over_its_input_or_one_output_twice(tmp_path, learned, cfg, hallway):
    import shutil

    src = tmp_path / "p.json"
    shutil.copy(learned, src)
    before = src.read_bytes()
    with pytest.raises(ValueError, match="is the learned policy itself"):
        compress(cfg, hallway, src, src, None, "x", 2)
    with pytest.raises(ValueError, match="is the learned policy itself"):
        compress(cfg, hallway, src, tmp_path / "c.json", tmp_path / "." / "p.json", "x", 2)
    with pytest.raises(ValueError, match="and the header are both"):
        compress(cfg, hallway, src, tmp_path / "c.json", tmp_path / "c.json", "x", 2)
    assert src.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.json"], "nothing written"


@pytest.mark.parametrize("w", [0.0, -1.0, float("nan")])
def test_compress_refuses_a_v_weight_that_is_not_positive(tmp_path, learned, cfg, hallway, w):
    with pytest.raises(ValueError, match="v_weight must be a finite number > 0"):
        compress(cfg, hallway, learned, tmp_path / "c.json", None, "x", 3, v_weight=w)
    assert not (tmp_path / "c.json").exists()


@pytest.mark.parametrize("w", [0.0, -2.0, float("inf")])
def test_compress_refuses_an_h_weight_that_is_not_positive(tmp_path, learned, cfg, hallway, w):
    with pytest.raises(ValueError, match="h_weight must be a finite number > 0"):
        compress(cfg, hallway, learned, tmp_path / "c.json", None, "x", 3, h_weight=w)
    assert not (tmp_path / "c.json").exists()


def test_h_weight_stretches_the_stored_h_scale(tmp_path, learned, cfg, hallway):
    one, three = (
        compress(cfg, hallway, learned, tmp_path / f"{w}.json", None, "x", 3, h_weight=w)[0]
        for w in (1.0, 3.0)
    )
    assert (one["h_weight"], three["h_weight"]) == (1.0, 3.0)
    assert three["scale"][:2] == one["scale"][:2]
    assert three["scale"][2] == pytest.approx(3 * one["scale"][2], rel=1e-6)
    # the lookup reads the stretched scale from the file
    assert ClusterPolicy.load(tmp_path / "3.0.json").scale[2] == pytest.approx(three["scale"][2])


def test_compress_records_v_weight_and_v_weight_shapes_the_clusters(
    tmp_path, learned, cfg, hallway
):
    docs = {
        w: compress(
            cfg, hallway, learned, tmp_path / f"{w}.json", None, "x", 3, v_weight=w, clusters=3
        )[0]
        for w in (0.5, 4.0)
    }
    assert docs[0.5]["v_weight"] == 0.5 and docs[4.0]["v_weight"] == 4.0
    assert docs[0.5]["means"] != docs[4.0]["means"]


def test_the_kept_k_is_the_smallest_within_tolerance(tmp_path, learned, cfg, hallway):
    """Each candidate K is evaluated on the validation worlds against the full policy there;
    the first within tolerance (at the full policy's success rate) is kept and the search stops;
    with no tolerance met, the fastest is kept and the reason says so."""
    doc, _ = compress(cfg, hallway, learned, tmp_path / "a.json", None, "x", 3, tolerance=1e9)
    sel = doc["selection"]
    assert [c["clusters"] for c in sel["candidates"]] == [1] and sel["chosen"] == 1
    assert len(doc["velocities"]) == 1 and "smallest K within" in sel["reason"]
    doc, _ = compress(cfg, hallway, learned, tmp_path / "b.json", None, "x", 3, tolerance=0.0)
    sel = doc["selection"]
    cands = sel["candidates"]
    ks = [c["clusters"] for c in cands]
    assert ks == sorted(ks) and len(doc["velocities"]) == sel["chosen"]
    ok = [c for c in cands if c["ratio"] <= 1.0 and c["success"] >= sel["full_success"]]
    if ok:  # the first that meets it is kept, and nothing after it was tried
        assert sel["chosen"] == ok[0]["clusters"] == ks[-1]
    else:
        assert "no K <= 3" in sel["reason"]
        assert sel["chosen"] == min(cands, key=lambda c: c["ratio"])["clusters"]


def test_clusters_fixes_k(tmp_path, learned, cfg, hallway):
    doc, _ = compress(cfg, hallway, learned, tmp_path / "a.json", None, "x", 3, clusters=2)
    assert len(doc["velocities"]) == doc["selection"]["chosen"] == 2
    assert "as asked" in doc["selection"]["reason"]


def test_validation_worlds_must_not_be_the_sampled_ones(tmp_path, learned, cfg, hallway):
    with pytest.raises(ValueError, match="overlap the sampled worlds 1..3"):
        compress(cfg, hallway, learned, tmp_path / "a.json", None, "x", 3, validation_seed=3)
    assert not (tmp_path / "a.json").exists()


def test_phi_is_clustered_on_the_circle():
    """Samples on both sides of phi = +-pi: their mean heading is +-pi (normalized 0 or 1), not
    0 (normalized 0.5) as a linear mean would make it; and the two sides are neighbours in the
    clustered space."""
    offset, scale = np.array([0.0, -math.pi, -16.0]), np.array([0.1, 1 / (2 * math.pi), 0.1])
    phi = np.array([math.pi - 0.1, -math.pi + 0.1, math.pi - 0.05, -math.pi + 0.05])
    X = np.column_stack([np.full(4, 5.0), phi, np.full(4, -10.0)])
    v = np.ones(4)
    Z = compress_mod._embed(X, v, offset, scale, 0.0, 1.0, 0.5)
    means, _, _ = compress_mod._cluster_means(Z, v, np.zeros(4, dtype=int))
    assert min(means[0, 1], 1.0 - means[0, 1]) < 1e-6
    chord = 2 * math.sin(0.1) / (2 * math.pi)  # 0.2 rad apart round the circle, not 2 pi - 0.2
    assert np.linalg.norm(Z[0] - Z[1]) == pytest.approx(chord, rel=1e-9)


def test_the_compression_benchmark_refuses_bad_arguments_before_any_work(capsys):
    """`make compression`'s seeds and evaluation size are checked before anything is learned."""
    import argparse

    from tools import compression as bench

    assert bench._seeds("1-8") == list(range(1, 9)) and bench._seeds("3,5") == [3, 5]
    for bad in ("x", "1-", "", "-2"):
        with pytest.raises(argparse.ArgumentTypeError):
            bench._seeds(bad)
    with pytest.raises(SystemExit) as e:
        bench.main(["--eval-episodes", "1"])
    assert e.value.code == 2 and "--eval-episodes must be >= 2" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        bench.main(["--json"])
    assert e.value.code == 2 and "--json writes beside --out" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        bench.main(["--h-weight", "0"])
    assert e.value.code == 2 and "--h-weight must be a finite number > 0" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        bench.main(["--set", "learning.rbf_counts=[1,3,4]"])
    assert e.value.code == 2 and "rbf_counts" in capsys.readouterr().err


def test_the_compression_benchmark_caches_a_policy_under_its_config():
    """A policy cached by `make compression` is not reused after the config changes."""
    from blurnav.sim.scenario import load_scenario
    from blurnav.trainer.config import load_config
    from tools import compression as bench

    hallway = load_scenario("hallway")
    shipped = bench.policy_path(load_config(), hallway, 1, 500)
    assert shipped == bench.policy_path(load_config(), hallway, 1, 500)
    other = load_config(None, ["learning.rbf_counts=[20,3,4]"])
    assert len({shipped, bench.policy_path(other, hallway, 1, 500),
                bench.policy_path(load_config(), hallway, 2, 500),
                bench.policy_path(load_config(), hallway, 1, 400)}) == 4  # fmt: skip


def test_cells_is_the_runtime_lookup():
    """The refinement's objective looks clusters up as ClusterPolicy (and nav_policy.c) does,
    phi the shorter way round included."""
    rng = np.random.default_rng(5)
    offset = np.array([0.0, -math.pi, -16.0], np.float32)
    scale = np.array([0.1, 1 / (2 * math.pi), 0.3], np.float32)
    means = rng.uniform(0, 1, (6, 3)).astype(np.float32)
    pol = ClusterPolicy(offset, scale, means, np.ones(6))
    X = np.column_stack(
        [rng.uniform(0, 10, 400), rng.uniform(-math.pi, math.pi, 400), rng.uniform(-16, -13, 400)]
    )
    N = (X.astype(np.float32) - offset) * scale
    got = compress_mod.cells(N, means, compress_mod.TWO_PI_F32 * abs(scale[1]))
    assert list(got) == [pol.nearest(*x) for x in X]


def test_refine_finds_the_policys_threshold_from_a_bad_start():
    """Samples whose regret says: slow (action 0) above h = 0.6, fast (action 1) below. Two
    means that split the samples along d instead (the wrong axis), both cells mostly fast: the
    search moves them until the lookup makes (almost) no regret, and never ends above its start
    (both fast)."""
    rng = np.random.default_rng(1)
    N = rng.uniform(0, 1, (500, 3)).astype(np.float32)
    slow = N[:, 2] > 0.6
    R = np.column_stack([np.where(slow, 0.0, 1.0), np.where(slow, 1.0, 0.0)])
    start = np.array([[0.25, 0.5, 0.5], [0.75, 0.5, 0.5]], np.float32)
    a0 = np.array([1, 1])
    start_cost = R[np.arange(500), a0[compress_mod.cells(N, start, np.float32(1.0))]].sum()
    means, actions, cost = compress_mod.refine(N, R, np.float32(1.0), start)
    assert cost <= start_cost and start_cost == slow.sum()
    assert cost <= 0.02 * len(N), f"{cost} of {len(N)} samples on the wrong side"
    lookup = actions[compress_mod.cells(N, means, np.float32(1.0))]
    assert cost == R[np.arange(500), lookup].sum(), "the returned cost is the lookup's"
    assert sorted(actions) == [0, 1]
    again = compress_mod.refine(N, R, np.float32(1.0), start)
    assert np.array_equal(again[0], means) and np.array_equal(again[1], actions), "deterministic"


def test_refined_clusters_hold_actions_and_no_more_regret_than_x_means(
    tmp_path, learned, cfg, hallway
):
    """The default refinement stores one of the learned policy's actions per cluster, counts the
    samples as the lookup assigns them, and never leaves more Q-regret than X-means' model of the
    same K (whose velocities count as the nearest actions)."""
    docs = {
        r: compress(
            cfg, hallway, learned, tmp_path / f"{r}.json", None, "x", 3, clusters=2, refine_with=r
        )
        for r in ("q_regret", "none")
    }
    (doc, (X, _, labels)), (plain, _) = docs["q_regret"], docs["none"]
    assert doc["refine"] == "q_regret" and plain["refine"] == "none"
    actions = set(np.float32(cfg.policy.actions).tolist())
    assert set(doc["velocities"]) <= actions
    pol = ClusterPolicy.load(tmp_path / "q_regret.json")
    nearest = [pol.nearest(*x) for x in X]
    assert list(labels) == list(np.unique(nearest, return_inverse=True)[1]), "the lookup's cells"
    assert doc["counts"] == np.bincount(nearest, minlength=2).tolist()
    (c,), (p,) = doc["selection"]["candidates"], plain["selection"]["candidates"]
    assert c["regret"] <= p["regret"]


def test_compress_refuses_an_unknown_refinement(tmp_path, learned, cfg, hallway):
    with pytest.raises(ValueError, match="refine must be one of q_regret, none"):
        compress(cfg, hallway, learned, tmp_path / "c.json", None, "x", 3, refine_with="greedy")
    assert not (tmp_path / "c.json").exists()


def test_the_cli_offers_the_refinements_compress_knows():
    from blurnav.trainer import cli

    sub = next(a for a in cli._parser()._actions if a.dest == "cmd").choices["compress"]
    refine = next(a for a in sub._actions if a.dest == "refine")
    assert tuple(refine.choices) == compress_mod.REFINE and refine.default == compress_mod.REFINE[0]


def test_tune_keeps_only_changes_that_measure_better_and_stops_at_its_budget():
    """The coordinate search on measured cost: from a start away from the optimum it ends lower,
    keeps no change that lowers success, counts every evaluation and never exceeds its budget."""
    target = np.array([[0.3, 0.5, 0.5]], dtype=np.float32)
    calls = []

    def cost(m, v):
        calls.append((m.copy(), v.copy()))
        score = float(np.abs(m - target).sum() + abs(float(v[0]) - 0.2))
        return score, 0.0 if v[0] < 0.25 else 1.0  # below 0.3 m/s it "fails"

    start_m, start_v = np.array([[0.7, 0.5, 0.1]], np.float32), np.array([1.0], np.float32)
    m, v, log = compress_mod.tune(cost, start_m, start_v, [0.1, 0.2, 0.3, 0.4, 1.0], 200)
    assert log["evaluations"] == len(calls) < 200, "it stops when a sweep keeps nothing"
    assert log["score"] < log["start"] and log["score"] == cost(m, v)[0]
    assert float(v[0]) == pytest.approx(0.3), "0.2 m/s would score lower but fails"
    np.testing.assert_allclose(m, target, atol=1e-5)
    assert log["kept"][0].startswith("v[0] 1 -> 0.4") and len(log["kept"]) >= 5
    calls.clear()
    again = compress_mod.tune(cost, start_m, start_v, [0.1, 0.2, 0.3, 0.4, 1.0], 3)
    assert again[2]["evaluations"] == len(calls) == 3, "the budget counts the start"
    assert compress_mod.tune(cost, start_m, start_v, [0.1, 0.2, 0.3, 0.4, 1.0], 200)[2] == log


def test_compress_tunes_on_its_own_worlds_and_keeps_it_only_if_validation_agrees(
    tmp_path, learned, cfg, hallway
):
    doc, _ = compress(
        cfg,
        hallway,
        learned,
        tmp_path / "a.json",
        None,
        "x",
        3,
        tune_episodes=2,
        tune_seed=2001,
        tune_evaluations=4,
    )
    t = doc["tuning"]
    assert t["evaluations"] <= 4 and (t["seed"], t["episodes"]) == (2001, 2)
    assert t["tuned_gmean_s"] <= t["start_gmean_s"]
    faster = t["validation_tuned_s"] <= t["validation_untuned_s"]
    assert t["kept"] == (
        faster and t["validation_tuned_success"] >= t["validation_untuned_success"]
    )
    assert t["validation_untuned_s"] == doc["selection"]["candidates"][-1]["time_s"]
    from blurnav.trainer.check import used_seeds

    assert used_seeds(doc, None)["compression tuning"] == {2001, 2002}
    with pytest.raises(ValueError, match="the tuning worlds 1002..1003 overlap the validation"):
        compress(
            cfg,
            hallway,
            learned,
            tmp_path / "b.json",
            None,
            "x",
            3,
            tune_episodes=2,
            tune_seed=1002,
        )
    assert "tuning" not in compress(cfg, hallway, learned, tmp_path / "c.json", None, "x", 3)[0]


def test_a_k_failing_more_than_the_full_policy_stops_and_runs_on_only_if_none_is_kept(
    tmp_path, learned, cfg, hallway, monkeypatch
):
    """A candidate with more failed validation episodes than the full policy cannot be kept: it
    stops after the chunk that shows it (at
    least 2 episodes, to be paired). Only if no K is kept do the stopped ones run every
    validation world, so the fastest is chosen on all of them. (Failures injected by
    relabelling the candidates' real episodes.)"""
    import dataclasses

    real, calls = compress_mod.run_many, []
    failing = {"clusters(K=1)"}

    def run_many(cfg_, scenario, policy, seeds, *a, **kw):
        rs = real(cfg_, scenario, policy, seeds, *a, **kw)
        spec = getattr(policy, "spec", "")
        calls.append((spec, list(seeds)))
        if spec in failing or "all" in failing and spec.startswith("clusters("):
            rs = [dataclasses.replace(r, success=False, outcome="timeout") for r in rs]
        return rs

    monkeypatch.setattr(compress_mod, "run_many", run_many)
    monkeypatch.setattr(compress_mod, "REJECT_CHUNK", 1)

    def select(name):
        out = tmp_path / f"{name}.json"
        return compress(
            cfg, hallway, learned, out, None, "x", 3, validation_episodes=4, tolerance=1e9
        )[0]

    doc = select("a")
    cands = doc["selection"]["candidates"]
    assert [(c["clusters"], c["episodes"]) for c in cands] == [(1, 2), (2, 4)]
    assert [s for spec, s in calls if spec == "clusters(K=1)"] == [[1001], [1002]]
    assert doc["selection"]["chosen"] == 2
    calls.clear()
    failing.add("all")
    doc = select("b")
    cands = doc["selection"]["candidates"]
    assert all(c["episodes"] == 4 and c["success"] == 0 for c in cands)
    assert "kept the fastest" in doc["selection"]["reason"]
    assert doc["selection"]["chosen"] == min(cands, key=lambda c: c["ratio"])["clusters"]
    assert [1001, 1002, 1003, 1004] in [s for spec, s in calls if spec == "clusters(K=1)"]


def test_the_tuning_reruns_only_episodes_a_change_alters_and_gets_what_rerunning_all_gets(
    tmp_path, learned, cfg, hallway, monkeypatch
):
    """An episode none of whose decisions a change alters is taken as it was: the tuning ends
    exactly where running every episode for every policy ends, having run fewer."""
    kw = dict(tune_episodes=6, tune_seed=2001, tune_evaluations=12, validation_episodes=4)
    doc, _ = compress(cfg, hallway, learned, tmp_path / "a.json", None, "x", 3, **kw)
    monkeypatch.setattr(compress_mod._Replays, "_same", lambda self, policy, episode: False)
    every, _ = compress(cfg, hallway, learned, tmp_path / "b.json", None, "x", 3, **kw)
    t, e = doc["tuning"], every["tuning"]
    assert e["episodes_run"] == 6 * e["evaluations"]
    assert t["episodes_run"] < e["episodes_run"], "some episodes were taken as they were"
    assert {k: v for k, v in t.items() if k != "episodes_run"} == {
        k: v for k, v in e.items() if k != "episodes_run"
    }
    assert doc["means"] == every["means"] and doc["velocities"] == every["velocities"]
