"""Beyond the paper: a DQN (stable-baselines3) on the same Gymnasium environment, with the same
number of environment steps as the hallway's Sarsa(lambda) run (500 episodes, the same config)
and with 10x that, evaluated greedily on the same 100 seeds. An optional extra (`pip install
.[deep]`, CPU torch); `make deep` runs it:

    python -m research.deep --sarsa results/policy_hallway.json --out results/deep

The observation is scaled to about unit range (d / 10 m, phi / pi, (h + 10) / 10) before the
network, as the RBF grid normalizes it for Sarsa.
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np

from blurnav.runtime_py.features import Features
from blurnav.runtime_py.fileio import write_text_atomic
from blurnav.runtime_py.policies.learned import LearnedPolicy
from blurnav.sim.scenario import load_scenario
from blurnav.trainer.argtypes import seed_int
from blurnav.trainer.config import load_config
from blurnav.trainer.env import BlurNavEnv
from blurnav.trainer.evaluate import summarize
from blurnav.trainer.loop import run_episode
from blurnav.trainer.report import add_cache_argument, default_cache

__all__ = ["DQNPolicy", "main"]

SCALE = np.array([0.1, 1 / np.pi, 0.1], dtype=np.float32)
OFFSET = np.array([0.0, 0.0, 10.0], dtype=np.float32)


def _scaled(obs: np.ndarray) -> np.ndarray:
    return ((obs + OFFSET) * SCALE).astype(np.float32)


class DQNPolicy:
    """A trained sb3 DQN as a runtime policy (features -> v_target)."""

    def __init__(self, model, actions, spec: str):
        self.model, self.actions, self.spec = model, actions, spec

    def __call__(self, f: Features) -> float:
        obs = _scaled(np.array([f.d, f.phi, f.h], dtype=np.float32))
        a, _ = self.model.predict(obs, deterministic=True)
        return self.actions[int(a)]


def _mcu_cost(model) -> dict:
    params = sum(p.numel() for p in model.q_net.parameters())
    layers = [m for m in model.q_net.q_net if hasattr(m, "weight")]
    macs = sum(m.weight.numel() for m in layers)
    return {"parameters": int(params), "bytes_float32": int(4 * params), "macs_per_decision": macs}


def main(argv=None) -> int:
    import gymnasium as gym

    ap = argparse.ArgumentParser(prog="python -m research.deep")
    ap.add_argument(
        "--sarsa",
        default="results/policy_hallway.json",
        help="the Sarsa(lambda) policy learned on the hallway with the same config (one run)",
    )
    ap.add_argument("--out", default="results/deep")
    add_cache_argument(ap, "the DQN weights")
    ap.add_argument("--seed", type=seed_int, default=1)
    ap.add_argument("--clusters", default="results/policy.clusters.json")
    ap.add_argument("--multiples", default="1,10", help="budgets in units of the Sarsa steps")
    ap.add_argument(
        "--report-only", action="store_true", help="rebuild deep.md from the saved DQN results"
    )
    args = ap.parse_args(argv)
    cfg = load_config()
    scenario = load_scenario("hallway")
    sarsa = json.loads(Path(args.sarsa).read_text())
    if not isinstance(sarsa.get("curve"), dict):
        ap.exit(2, f"deep: {args.sarsa} is not one learning run (no 'curve'): give one run\n")
    budget = int(sum(sarsa["curve"]["steps"]))  # decisions = environment steps of its episodes
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    cache = Path(args.cache or default_cache(out))  # the models and their evaluations
    if args.report_only:
        for mult in (int(m) for m in args.multiples.split(",")):
            rows.append(json.loads((cache / f"dqn_x{mult}.json").read_text()))
            if rows[-1]["env_steps"] != budget * mult:
                ap.exit(2, f"deep: {cache}/dqn_x{mult}.json was learned with another budget\n")
        write_report(args.sarsa, args.clusters, out, rows, budget)
        return 0
    try:
        import torch
        from stable_baselines3 import DQN
    except ImportError as e:
        raise SystemExit(
            f"python -m research.deep needs the deep extra ({e}): "
            "pip install -r requirements-deep.txt (make deep does)"
        ) from None
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    for mult in (int(m) for m in args.multiples.split(",")):
        env = gym.wrappers.TransformObservation(
            BlurNavEnv(scenario, cfg, runtime="c"),
            _scaled,
            gym.spaces.Box(-np.inf, np.inf, (3,), np.float32),
        )
        model = DQN(
            "MlpPolicy",
            env,
            seed=args.seed,
            verbose=0,
            learning_starts=1000,
            exploration_fraction=0.3,
            target_update_interval=1000,
            device="cpu",
        )
        t0 = time.perf_counter()
        model.learn(total_timesteps=budget * mult)
        wall = time.perf_counter() - t0
        cache.mkdir(parents=True, exist_ok=True)
        model.save(cache / f"dqn_x{mult}")
        pol = DQNPolicy(model, cfg.policy.actions, f"dqn:x{mult}")
        res = [run_episode(cfg, scenario, pol, s, runtime="c") for s in range(1, 101)]
        s = summarize(pol.spec, scenario, 1, res).to_json()
        s |= {"env_steps": budget * mult, "train_wall_s": round(wall, 1), "mcu": _mcu_cost(model)}
        write_text_atomic(cache / f"dqn_x{mult}.json", json.dumps(s))
        rows.append(s)
        print(
            f"DQN x{mult}: {budget * mult} steps in {wall:.0f} s: {s['time_mean_s']:.2f} ± "
            f"{s['time_ci95_s']:.2f} s, success {s['success_rate']:.0%}",
            flush=True,
        )
    write_report(args.sarsa, args.clusters, out, rows, budget)
    return 0


def write_report(sarsa_path, clusters_path, out: Path, rows: list[dict], budget: int) -> None:
    """deep.md: the DQN runs beside the Sarsa(lambda) policy (evaluated here on seeds 1..100),
    the bytes of its RBF weights and of the shipped cluster policy's data (trainer.compress
    table_sizes)."""
    from blurnav.runtime_py.policies.clusters import ClusterPolicy
    from blurnav.trainer.compress import table_sizes

    cfg = load_config()
    scenario = load_scenario("hallway")
    lp = LearnedPolicy.load(sarsa_path)
    res = [run_episode(cfg, scenario, lp, s) for s in range(1, 101)]
    base = summarize(lp.spec, scenario, 1, res).to_json()
    k = len(ClusterPolicy.load(clusters_path).velocities)
    size = table_sizes(lp, k)
    lines = [
        "| learner | env steps | train wall [s] | time to goal [s] | success | on the MCU |",
        "|---|---|---|---|---|---|",
        f"| Sarsa(λ) + RBF (`{sarsa_path}`) | {budget} | `make bench` | "
        f"{base['time_mean_s']:.2f} ± {base['time_ci95_s']:.2f} | {base['success_rate']:.0%} | "
        f"{size['rbf_weights']} B of RBF weights; compressed as the shipped policy is: "
        f"{size['cluster_data']} B of cluster data ({k} clusters), nearest-mean lookup |",
    ]
    for s in rows:
        m = s["mcu"]
        lines.append(
            f"| DQN (sb3, MLP 64-64) | {s['env_steps']} | {s['train_wall_s']:.0f} | "
            f"{s['time_mean_s']:.2f} ± {s['time_ci95_s']:.2f} | {s['success_rate']:.0%} | "
            f"{m['bytes_float32']} B of weights, {m['macs_per_decision']} MACs per decision |"
        )
    (out / "deep.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    raise SystemExit(main())
