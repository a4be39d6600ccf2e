import json
import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from blurnav.runtime_py.policies import PolicyError, parse_policy
from blurnav.runtime_py.policies.artifact import write_artifact
from blurnav.runtime_py.policies.learned import LearnedPolicy
from blurnav.runtime_py.rbf import RBFGrid
from blurnav.trainer.config import ConfigError, load_config
from blurnav.trainer.env import ENV_ID, BlurNavEnv
from blurnav.trainer.sarsa import SarsaLambda, sarsa_update_loop, true_online_update_loop
from blurnav.trainer.train import checkpoint_path, train


def test_env_passes_gymnasium_checker_and_is_registered():
    env = gym.make(ENV_ID)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.action_space.n == 5


def test_env_reset_is_reproducible_and_rewards_follow_eq11(cfg):
    env = BlurNavEnv("hallway", cfg)

    def rollout(seed):
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for _ in range(12):
            obs, r, term, trunc, info = env.step(4)
            out.append((obs, r))
            assert r == -cfg.policy.decision_period or (term and r == 100.0)
        return out

    a, b, c = rollout(3), rollout(3), rollout(4)
    assert all(np.array_equal(x[0], y[0]) for x, y in zip(a[1:], b[1:], strict=True))
    assert not all(np.array_equal(x[0], y[0]) for x, y in zip(a[1:], c[1:], strict=True))


def test_env_terminates_at_goal_with_100(cfg):
    env = BlurNavEnv("hallway_2m", cfg)
    env.reset(seed=1)
    total, steps = 0.0, 0
    while True:
        _, r, term, trunc, info = env.step(1)  # 0.2 m/s: never lost
        total += r
        steps += 1
        if term or trunc:
            break
    assert term and info["at_goal"] and r == 100.0
    assert total == pytest.approx(100.0 - cfg.policy.decision_period * (steps - 1))


def test_getting_lost_returns_what_running_out_the_timeout_does(cfg):
    # outdoors at 1.0 m/s the robot leaves the mapped area within seconds; it must not pay
    # less than a robot that drives on until the timeout (the evaluation counts it there)
    env = BlurNavEnv("outdoor", cfg)
    env.reset(seed=2)
    total, steps = 0.0, 0
    while True:
        _, r, term, trunc, info = env.step(4)
        total += r
        steps += 1
        if term or trunc:
            break
    dt = cfg.policy.decision_period
    assert term and info["lost"] and not info["at_goal"]
    decisions = math.ceil(env.scenario.timeout_s / dt)
    assert steps < decisions / 10 and r < -dt * decisions / 2
    assert total == pytest.approx(-dt * decisions)


def test_getting_lost_discounted_returns_the_learner_what_running_out_the_timeout_does():
    # learning.lost = "discounted": the discounted return of a lost episode is the discounted
    # return of -dt on every decision up to the timeout, less than the undiscounted seconds left
    cfg = load_config(overrides=['learning.lost="discounted"'])
    gamma = cfg.learning_per_decision.gamma
    env = BlurNavEnv("outdoor", cfg)
    env.reset(seed=2)
    ret, steps = 0.0, 0
    while True:
        _, r, term, trunc, info = env.step(4)
        ret += gamma**steps * r
        steps += 1
        if term or trunc:
            break
    dt = cfg.policy.decision_period
    decisions = math.ceil(env.scenario.timeout_s / dt)
    assert term and info["lost"] and steps < decisions / 10
    assert ret == pytest.approx(-dt * (1 - gamma**decisions) / (1 - gamma))
    left = decisions - (steps - 1)
    assert -dt * left < r < -dt * 1.5, "discounted: more than a step, less than the seconds left"


def test_rbf_features_are_normalized_and_periodic_in_phi():
    g = RBFGrid((10, 6, 8), (0.0, 9.0), (-16.0, -6.0), 1.0)
    f = g.features(3.0, 0.2, -10.0)
    assert f.shape == (480,) and f.sum() == pytest.approx(1.0) and (f >= 0).all()
    assert np.allclose(g.features(3.0, math.pi - 1e-9, -10.0), g.features(3.0, -math.pi, -10.0))
    assert np.allclose(g.features(50.0, 0.0, -99.0), g.features(9.0, 0.0, -16.0)), "clipped"


def _learner_and_loop_copy(traces: str, seed: int):
    """A learner with random weights, and the plain-list copies of W and e the loops update."""
    L = load_config(overrides=[f'learning.traces="{traces}"']).learning
    grid = RBFGrid((4, 3, 3), (0.0, 9.0), (-16.0, -6.0), 1.0)
    rng = np.random.default_rng(seed)
    learner = SarsaLambda(grid, 5, L, weights=rng.normal(size=(5, grid.n_features)))
    return L, grid, rng, learner, learner.W.tolist(), np.zeros((5, grid.n_features)).tolist()


def test_vectorized_sarsa_update_equals_plain_loop():
    L, grid, rng, learner, W, e = _learner_and_loop_copy("replacing", 0)
    for t in range(40):
        phi = grid.features(*rng.uniform([0, -3, -16], [9, 3, -6]))
        phi2 = grid.features(*rng.uniform([0, -3, -16], [9, 3, -6]))
        a, a2 = int(rng.integers(5)), int(rng.integers(5))
        r = float(rng.normal())
        a2 = None if t % 13 == 12 else a2  # some terminal transitions
        d_fast = learner.update(phi, a, r, phi2, a2)
        d_loop = sarsa_update_loop(W, e, phi, a, r, phi2, a2, L.alpha, L.gamma, L.lambda_)
        assert d_fast == pytest.approx(d_loop, rel=1e-12, abs=1e-12)
        if a2 is None:
            learner.reset_traces()
            e = np.zeros((5, grid.n_features)).tolist()
    assert np.allclose(learner.W, np.array(W), rtol=1e-12, atol=1e-12)
    assert np.allclose(learner.e, np.array(e), rtol=1e-12, atol=1e-12)


def test_vectorized_true_online_update_equals_plain_loop():
    L, grid, rng, learner, W, e = _learner_and_loop_copy("true_online", 1)
    q_old = 0.0
    phi, a = grid.features(*rng.uniform([0, -3, -16], [9, 3, -6])), int(rng.integers(5))
    for t in range(40):
        phi2 = grid.features(*rng.uniform([0, -3, -16], [9, 3, -6]))
        a2 = None if t % 13 == 12 else int(rng.integers(5))  # some terminal transitions
        r = float(rng.normal())
        d_fast = learner.update(phi, a, r, phi2, a2)
        d_loop, q_old = true_online_update_loop(
            W, e, q_old, phi, a, r, phi2, a2, L.alpha, L.gamma, L.lambda_
        )
        assert d_fast == pytest.approx(d_loop, rel=1e-12, abs=1e-12)
        assert learner.q_old == pytest.approx(q_old, rel=1e-12, abs=1e-12)
        if a2 is None:
            learner.reset_traces()
            e, q_old = np.zeros((5, grid.n_features)).tolist(), 0.0
            phi2, a2 = grid.features(*rng.uniform([0, -3, -16], [9, 3, -6])), 0
        phi, a = phi2, a2  # a trajectory: each step starts where the last one ended
    assert np.allclose(learner.W, np.array(W), rtol=1e-12, atol=1e-12)
    assert np.allclose(learner.e, np.array(e), rtol=1e-12, atol=1e-12)


def _online_lambda_return_weights(W0, xs, rs, alpha, gamma, lam):
    """The online lambda-return algorithm (Sutton and Barto 2018, sec. 12.4), from scratch: at
    each horizon h, redo the updates of steps 0..h-1 from W0 toward the truncated lambda-returns
    G^lambda_{k:h}, whose n-step returns bootstrap with the diagonal weights w_{k+n-1}. xs[k] is
    the feature vector of (S_k, A_k) over all action blocks. Returns the diagonal weights."""
    diag = [W0]
    for h in range(1, len(rs) + 1):
        w = W0.copy()
        for k in range(h):

            def g(n, k=k):  # G_{k:k+n}
                ret = sum(gamma**i * rs[k + i] for i in range(n))
                return ret + gamma**n * diag[k + n - 1] @ xs[k + n]

            n_max = h - k
            g_lam = (1 - lam) * sum(lam ** (n - 1) * g(n) for n in range(1, n_max))
            g_lam += lam ** (n_max - 1) * g(n_max)
            w = w + alpha * (g_lam - w @ xs[k]) * xs[k]
        diag.append(w)
    return diag[-1]


def test_true_online_sarsa_equals_the_online_lambda_return_algorithm():
    """The defining property of true online Sarsa(lambda) with linear features (van Seijen et
    al. 2016, theorem 1), checked on a 6-step trajectory against a from-scratch reference."""
    cfg = load_config(overrides=['learning.traces="true_online"'])
    L = cfg.learning
    grid = RBFGrid((3, 3, 2), (0.0, 9.0), (-16.0, -6.0), 1.0)
    rng = np.random.default_rng(2)
    W0 = rng.normal(size=(5, grid.n_features))
    learner = SarsaLambda(grid, 5, L, weights=W0)
    steps = 6
    phis = [grid.features(*rng.uniform([0, -3, -16], [9, 3, -6])) for _ in range(steps + 1)]
    acts = [int(rng.integers(5)) for _ in range(steps + 1)]
    rs = [float(rng.normal()) for _ in range(steps)]
    for t in range(steps):
        learner.update(phis[t], acts[t], rs[t], phis[t + 1], acts[t + 1])
    xs = []
    for phi, act in zip(phis, acts, strict=True):
        x = np.zeros_like(W0)
        x[act] = phi
        xs.append(x.ravel())
    ref = _online_lambda_return_weights(W0.ravel(), xs, rs, L.alpha, L.gamma, L.lambda_)
    assert np.allclose(learner.W.ravel(), ref, rtol=1e-10, atol=1e-10)


def test_epsilon_greedy_explores_only_non_greedy_actions(cfg):
    grid = RBFGrid((2, 2, 2), (0.0, 9.0), (-16.0, -6.0), 1.0)
    learner = SarsaLambda(grid, 5, cfg.learning)
    learner.W[2] += 1.0  # action 2 greedy everywhere
    rng = np.random.default_rng(0)
    phi = grid.features(1.0, 0.0, -10.0)
    acts = np.array([learner.act(phi, rng, 0.1) for _ in range(20000)])
    assert np.mean(acts != 2) == pytest.approx(0.1, abs=0.01)
    assert set(acts[acts != 2]) == {0, 1, 3, 4}
    assert all(learner.act(phi, rng, 0.0) == 2 for _ in range(100))


def _act_reference(W, phi, rng, epsilon):
    """The epsilon-greedy choice as numpy spells it: ties and exploration by rng.choice."""
    q = W @ phi
    best = np.flatnonzero(q == q.max())
    greedy = int(best[0]) if len(best) == 1 else int(rng.choice(best))
    if epsilon > 0.0 and len(W) > 1 and rng.random() < epsilon:
        return int(rng.choice([a for a in range(len(W)) if a != greedy]))
    return greedy


def test_act_makes_the_draws_of_rng_choice(cfg):
    """Same actions and the same generator state as the rng.choice spelling, ties included
    (weights rounded to a coarse grid, so several actions often share the greatest Q)."""
    grid = RBFGrid((3, 3, 2), (0.0, 9.0), (-16.0, -6.0), 1.0)
    learner = SarsaLambda(grid, 5, cfg.learning)
    rng_w = np.random.default_rng(3)
    ours, theirs = np.random.default_rng(11), np.random.default_rng(11)
    ties = 0
    for _ in range(3000):
        learner.W = np.round(rng_w.normal(size=learner.W.shape), 0)
        phi = np.full(grid.n_features, 1.0 / grid.n_features)
        q = learner.W @ phi
        ties += int(np.count_nonzero(q == q.max()) > 1)
        assert learner.act(phi, ours, 0.3) == _act_reference(learner.W, phi, theirs, 0.3)
    assert ties > 100  # the tie-breaking draw was exercised
    assert ours.bit_generator.state == theirs.bit_generator.state


def test_act_refuses_weights_that_are_not_numbers(cfg):
    grid = RBFGrid((2, 2, 2), (0.0, 9.0), (-16.0, -6.0), 1.0)
    learner = SarsaLambda(grid, 5, cfg.learning)
    learner.W[3, 0] = np.nan
    with pytest.raises(FloatingPointError, match="not numbers"):
        learner.act(grid.features(1.0, 0.0, -10.0), np.random.default_rng(0), 0.1)


def _small_cfg(average_last=0):
    return load_config(
        overrides=["learning.checkpoint_every=2", f"learning.average_last={average_last}"]
    )


def test_training_writes_a_verifiable_artifact_and_is_reproducible(tmp_path, hallway):
    cfg = _small_cfg()
    a = train(cfg, hallway, 3, 7, tmp_path / "a.json")
    b = train(cfg, hallway, 3, 7, tmp_path / "b.json")
    assert (tmp_path / "a.json").read_bytes() == (tmp_path / "b.json").read_bytes()
    assert a["sha256"] == b["sha256"] and len(a["curve"]["time_s"]) == 3
    for key in ("weights", "rbf", "config", "seed", "curve", "sha256", "package_version"):
        assert key in a
    pol = parse_policy(f"learned:{tmp_path / 'a.json'}", cfg.policy)
    counts = cfg.learning.rbf_counts
    assert isinstance(pol, LearnedPolicy)
    assert pol.weights.shape == (5, counts[0] * counts[1] * counts[2])
    assert not checkpoint_path(tmp_path / "a.json").exists(), "checkpoint removed when done"


def test_artifact_weights_are_the_mean_over_the_last_episodes(tmp_path, hallway):
    # episode k depends only on the weights at its start and on (seed, k): a 2-episode run ends
    # with the weights the 3-episode run has after its second episode
    w2 = train(_small_cfg(0), hallway, 2, 5, tmp_path / "w2.json")["weights"]
    w3 = train(_small_cfg(0), hallway, 3, 5, tmp_path / "w3.json")["weights"]
    avg = train(_small_cfg(2), hallway, 3, 5, tmp_path / "avg.json")
    assert avg["averaged_episodes"] == 2
    np.testing.assert_array_equal(avg["weights"], (np.array(w2) + np.array(w3)) / 2)
    assert not np.array_equal(w2, w3)
    assert "averaged_episodes" not in train(_small_cfg(0), hallway, 1, 5, tmp_path / "o.json")
    # a window longer than the run averages over the whole run
    assert train(_small_cfg(9), hallway, 1, 5, tmp_path / "one.json")["averaged_episodes"] == 1


def _interrupted(cfg, hallway, out, episodes: int, at: int):
    """`out` after a run of seed 3 that Ctrl-C stopped where episode `at` ended."""

    def interrupt(k):
        if k == at:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(cfg, hallway, episodes, 3, out, on_episode=interrupt)
    return out


@pytest.mark.parametrize("average_last", [0, 3])
def test_resume_after_interruption_gives_the_uninterrupted_result(tmp_path, hallway, average_last):
    # with 3, the interruption after episode 3 falls inside the averaging window (episodes 3-5)
    cfg = _small_cfg(average_last)
    ref = train(cfg, hallway, 5, 3, tmp_path / "ref.json")

    out = _interrupted(cfg, hallway, tmp_path / "run.json", 5, at=3)
    assert not out.exists() and checkpoint_path(out).exists()
    assert json.loads(checkpoint_path(out).read_text())["next_episode"] == 3
    resumed = train(cfg, hallway, 5, 3, out, resume=True)
    assert resumed["weights"] == ref["weights"] and resumed["curve"] == ref["curve"]
    assert resumed["sha256"] == ref["sha256"]


def test_a_run_resumes_only_under_the_kernel_variables_it_began_with(
    tmp_path, hallway, monkeypatch
):
    """Interrupted, then resumed by a process with other kernel variables (trainer/kernels.py:
    another OPENBLAS_CORETYPE): refused with one line naming both, the checkpoint as it was;
    resumed under the first ones, it ends as the uninterrupted run."""
    cfg = _small_cfg(3)
    ref = train(cfg, hallway, 5, 3, tmp_path / "ref.json")

    out = _interrupted(cfg, hallway, tmp_path / "run.json", 5, at=3)
    kept = checkpoint_path(out).read_bytes()
    with monkeypatch.context() as m:
        m.setenv("OPENBLAS_CORETYPE", "SkylakeX")
        with pytest.raises(PolicyError, match="this process has .*OPENBLAS_CORETYPE='SkylakeX'"):
            train(cfg, hallway, 5, 3, out, resume=True)
    assert checkpoint_path(out).read_bytes() == kept and not out.exists()
    assert train(cfg, hallway, 5, 3, out, resume=True)["sha256"] == ref["sha256"]


def test_a_checkpoint_without_its_kernel_variables_is_refused_saying_so(tmp_path, hallway):
    cfg = _small_cfg()

    out = _interrupted(cfg, hallway, tmp_path / "run.json", 4, at=2)
    doc = json.loads(checkpoint_path(out).read_text())
    del doc["run"]["kernels"]  # as a checkpoint written before runs recorded them
    write_artifact(doc, checkpoint_path(out))
    with pytest.raises(PolicyError, match="no record of the kernel variables"):
        train(cfg, hallway, 4, 3, out, resume=True)


def _resume_until_done(cfg, hallway, out, episodes: int):
    """`make train` after an interruption: run again with --resume until the run completes."""
    while True:
        try:
            return train(cfg, hallway, episodes, 3, out, resume=checkpoint_path(out).exists())
        except KeyboardInterrupt:
            continue


def test_an_interrupt_in_the_middle_of_an_episode_resumes_to_the_same_policy(
    tmp_path, hallway, monkeypatch
):
    """Ctrl-C lands wherever the learner is: here inside a world tick (a KeyboardInterrupt
    raised from World.step, as SIGINT raises it in the middle of the arithmetic), at random
    ticks drawn from a fixed seed, mid-episode. The checkpoint must hold the weights of the
    last finished episode, so the resumed run learns each episode once and ends byte-identical."""
    from blurnav.sim.world import World

    cfg = _small_cfg(3)
    ref = train(cfg, hallway, 5, 3, tmp_path / "ref.json")
    real_step, calls = World.step, {"n": 0, "at": set()}

    def step(self, *a, **kw):
        calls["n"] += 1
        if calls["n"] in calls["at"]:
            raise KeyboardInterrupt
        return real_step(self, *a, **kw)

    monkeypatch.setattr(World, "step", step)
    total = sum(ref["curve"]["steps"]) * cfg.decision_ticks  # about the world ticks of the run
    rng = np.random.default_rng(7)
    for trial in range(3):
        calls["n"], calls["at"] = 0, {int(t) for t in rng.integers(1, total, size=2)}
        out = tmp_path / f"run{trial}.json"
        got = _resume_until_done(cfg, hallway, out, 5)
        assert got["sha256"] == ref["sha256"], (trial, sorted(calls["at"]))
        assert not checkpoint_path(out).exists()


def test_sigint_at_a_random_moment_resumes_to_the_same_policy(tmp_path, hallway):
    """A real SIGINT from a timer thread, at a random moment within a warm run's duration, with
    Python's own SIGINT handler in place (whatever an earlier test or library installed). A
    run that ends before its timer is cancelled, so the signal never lands outside training;
    trials continue until three signals have landed."""
    import os
    import signal
    import threading
    import time

    cfg = _small_cfg(3)
    ref = train(cfg, hallway, 5, 3, tmp_path / "ref.json")
    t0 = time.perf_counter()
    train(cfg, hallway, 5, 3, tmp_path / "warm.json")  # timed warm: imports and caches done
    duration = time.perf_counter() - t0
    rng = np.random.default_rng(11)
    landed, trials = 0, 0
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        while landed < 3 and trials < 12:
            out = tmp_path / f"run{trials}.json"
            trials += 1
            timer = threading.Timer(
                float(rng.uniform(0.1, 0.8)) * duration, os.kill, (os.getpid(), signal.SIGINT)
            )
            timer.start()
            try:
                try:
                    got = train(cfg, hallway, 5, 3, out)
                finally:
                    timer.cancel()  # the run ended first: no signal after it
            except KeyboardInterrupt:
                landed += 1
                got = _resume_until_done(cfg, hallway, out, 5)
            timer.join()
            assert got["sha256"] == ref["sha256"], trials
            assert not checkpoint_path(out).exists()
    finally:
        signal.signal(signal.SIGINT, old)
    assert landed == 3, f"{landed} of {trials} signals landed inside training"


def test_resume_refuses_another_runs_checkpoint(tmp_path, hallway):
    cfg = _small_cfg()
    out = tmp_path / "run.json"

    def interrupt(k):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(cfg, hallway, 5, 3, out, on_episode=interrupt)
    with pytest.raises(PolicyError, match="another run"):
        train(cfg, hallway, 5, 4, out, resume=True)
    # another length would average another window of episodes: refused, with the fix named
    with pytest.raises(PolicyError, match="a run of 5 episodes; resume it with --episodes 5"):
        train(cfg, hallway, 6, 3, out, resume=True)
    with pytest.raises(PolicyError, match="no checkpoint"):
        train(cfg, hallway, 5, 3, tmp_path / "other.json", resume=True)


@pytest.mark.parametrize(
    "edit",
    [
        {"next_episode": 1000},
        {"next_episode": True},
        {"next_episode": -1},
        {"next_episode": 2},  # its curve holds one episode
        {"seen": {"x": [0.0, 1.0]}},
        {"weights": [[1.0]]},
    ],
    ids=str,
)
def test_resume_refuses_an_edited_checkpoint_whose_parts_disagree(tmp_path, hallway, edit):
    """An edited checkpoint, its hash recomputed: a next episode past the run, a boolean, one
    its curve disagrees with, unknown ranges, weights of another shape; refused in one line, not
    resumed into a policy whose curve disagrees with its episode count."""
    from blurnav.runtime_py.policies.artifact import write_artifact

    cfg = _small_cfg()
    out = tmp_path / "run.json"

    def interrupt(k):
        if k == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(cfg, hallway, 5, 3, out, on_episode=interrupt)
    doc = json.loads(checkpoint_path(out).read_text())
    doc.pop("sha256")
    doc.update(edit)
    write_artifact(doc, checkpoint_path(out))
    with pytest.raises(PolicyError, match="--resume: "):
        train(cfg, hallway, 5, 3, out, resume=True)


@pytest.fixture(scope="module")
def artifact(tmp_path_factory, hallway):
    p = tmp_path_factory.mktemp("art") / "p.json"
    train(load_config(), hallway, 1, 1, p)
    return p


@pytest.mark.parametrize(
    "damage,msg",
    [
        (lambda t: t[: len(t) // 2], "truncated or not JSON"),
        (lambda t: t.replace('"format_version": 1', '"format_version": 99'), "format version 99"),
        (lambda t: t.replace('"seed": 1', '"seed": 2'), "does not match its sha256"),
        (lambda t: t.replace("blurnav-learned-policy", "blurnav-cluster-policy"), "expected"),
        (lambda t: "[1, 2]", "not a blurnav policy file"),
        (lambda t: t.replace('"seed": 1', '"seed": NaN'), "NaN in it"),
    ],
)
def test_damaged_artifacts_are_refused(tmp_path, artifact, cfg, damage, msg):
    bad = tmp_path / "bad.json"
    bad.write_text(damage(artifact.read_text()))
    with pytest.raises(PolicyError, match=msg):
        parse_policy(f"learned:{bad}", cfg.policy)


def test_missing_artifact(cfg, tmp_path):
    with pytest.raises(PolicyError, match="not found"):
        parse_policy(f"learned:{tmp_path / 'none.json'}", cfg.policy)


@pytest.mark.parametrize(
    "override,msg",
    [
        ("learning.alpha=0", "alpha: must be > 0"),
        ("learning.alpha=-0.1", "alpha: must be > 0"),
        ("learning.lambda_=1.5", "lambda_: must be <= 1"),
        ("learning.gamma=-0.1", "gamma: must be >= 0"),
        ("learning.epsilon=2", "epsilon: must be <= 1"),
        ("learning.d_range=[5.0, 1.0]", "high > low"),
        ("learning.rbf_counts=[10, 6]", "3 entries"),
        ("learning.average_last=-1", "average_last: must be >= 0"),
        ('learning.traces="accumulating"', "traces must be one of replacing, true_online"),
        ("learning.traces=1", "traces: must be a string"),
        ("policy.decision_period=0.25", "whole number"),
    ],
)
def test_out_of_range_hyperparameters_are_refused(override, msg):
    with pytest.raises(ConfigError, match=msg):
        load_config(overrides=[override])


def test_a_discount_per_second_keeps_the_problem_when_the_decision_period_changes():
    per_s = ["learning.discount_period=0.5"]
    L5 = load_config(overrides=[*per_s, "policy.decision_period=0.5"]).learning_per_decision
    L1 = load_config(overrides=[*per_s, "policy.decision_period=0.1"]).learning_per_decision
    base = load_config().learning
    assert (L5.gamma, L5.lambda_) == (base.gamma, base.lambda_)  # at its own period: the same
    # one second of time is discounted and decayed alike, whatever the period
    assert L1.gamma**10 == pytest.approx(L5.gamma**2, rel=1e-12)
    assert L1.lambda_**10 == pytest.approx(L5.lambda_**2, rel=1e-12)
    assert L1.gamma > base.gamma and L1.discount_period == 0.0
    # the shipped config: per 0.5 s, deciding every 0.2 s
    shipped = load_config().learning_per_decision
    assert shipped.gamma == pytest.approx(base.gamma**0.4, rel=1e-12)
    # per decision (0, the paper's): the period leaves gamma as it is
    per_d = ["learning.discount_period=0"]
    tied = load_config(overrides=[*per_d, "policy.decision_period=0.1"]).learning_per_decision
    assert (tied.gamma, tied.lambda_) == (base.gamma, base.lambda_)
    # and a switched-off discount period does not rename cached results
    assert "discount_period" not in load_config(overrides=per_d).cache_raw["learning"]
    assert load_config(overrides=per_s).cache_raw["learning"]["discount_period"] == 0.5


def _per_second(period: float):
    return load_config(
        overrides=[
            "learning.checkpoint_every=2",
            "learning.average_last=0",
            "learning.discount_period=0.5",
            f"policy.decision_period={period}",
        ]
    )


def _per_decision(period: float):
    return load_config(
        overrides=[
            "learning.checkpoint_every=2",
            "learning.average_last=0",
            "learning.discount_period=0",
            f"policy.decision_period={period}",
        ]
    )


def test_training_per_second_at_the_reference_period_learns_the_same_weights(tmp_path, hallway):
    a = train(_per_decision(0.5), hallway, 3, 7, tmp_path / "a.json")
    b = train(_per_second(0.5), hallway, 3, 7, tmp_path / "b.json")
    assert a["weights"] == b["weights"]
    # at another period the per-second discount is another gamma per decision: other weights
    c = train(_per_decision(0.1), hallway, 3, 7, tmp_path / "c.json")
    d = train(_per_second(0.1), hallway, 3, 7, tmp_path / "d.json")
    assert c["weights"] != d["weights"]
