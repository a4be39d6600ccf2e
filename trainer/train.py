"""Training: Sarsa(lambda) episodes on the Gymnasium environment, checkpoints, the policy artifact.

Episode k of a run with seed S draws its world from seed `episode_seed(S, k)` and its exploration
from its own generator seeded by (S, k): an episode depends only on the weights at its start and on
(S, k). So a run resumed from a checkpoint gives the same weights, bit for bit, as one that was
never interrupted.

With `learning.average_last` = N > 0 the policy artifact carries the mean of the weights after
each of the last N episodes (0: the last weights, as in the paper). Sarsa(lambda) with the
paper's constant alpha = 0.2 never settles: its weights keep moving by about alpha times the TD
errors, so the greedy policy of the last episode is one noisy draw around what it learned.
Averaging the iterates (Polyak and Juditsky 1992) leaves the learning itself unchanged (README,
"Which weights to ship"). `average_policies` does the same across runs: the mean of the weights
of several runs that differ only in their seed, one policy of the same form (Q is linear in the
weights, so it is the mean of their Q functions).
"""

import dataclasses
import importlib.metadata
import json
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
from tqdm import tqdm

from blurnav.protocol.inputs import load_json
from blurnav.runtime_py.fileio import write_text_atomic
from blurnav.runtime_py.policies import PolicyError
from blurnav.runtime_py.policies.artifact import content_hash, load_artifact, write_artifact
from blurnav.runtime_py.policies.learned import LEARNED_FORMAT, LEARNED_VERSION, LearnedPolicy
from blurnav.runtime_py.rbf import RBFGrid
from blurnav.sim.generator import FAMILIES, Family, generate
from blurnav.sim.scenario import Scenario
from blurnav.trainer.config import Config
from blurnav.trainer.env import BlurNavEnv
from blurnav.trainer.kernels import kernel_environment
from blurnav.trainer.sarsa import SarsaLambda

__all__ = [
    "CHECKPOINT_FORMAT",
    "average_policies",
    "checkpoint_path",
    "episode_seed",
    "grid_of",
    "train",
]

CHECKPOINT_FORMAT = "blurnav-train-checkpoint"
CHECKPOINT_VERSION = (
    4  # 2: the running weight sum of learning.average_last; 3: run.episodes; 4: seen
)
CURVE_KEYS = ("time_s", "return", "success", "steps", "stops")


def episode_seed(seed: int, k: int) -> int:
    """World seed of training episode k (a different stream from evaluation's seeds S + i)."""
    return int(np.random.SeedSequence([seed, k]).generate_state(1)[0])


def _explore_rng(seed: int, k: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([seed, k, 1]))


def scenario_name(scenario) -> str:
    """What a policy artifact names as its training world: the scenario's name, or for a
    family `family:NAME:DIGEST` (the digest of its ranges, so an edited family is another), for
    several families `family:A+B:DIGEST`."""
    if isinstance(scenario, FAMILIES):
        scenario = (scenario,)
    if isinstance(scenario, tuple):
        names = "+".join(f.name for f in scenario)
        digest = content_hash({"families": [dataclasses.asdict(f) for f in scenario]})[:12]
        return f"family:{names}:{digest}"
    return scenario.name


def grid_of(cfg: Config) -> RBFGrid:
    L = cfg.learning
    return RBFGrid(tuple(L.rbf_counts), tuple(L.d_range), tuple(L.h_range), L.rbf_width, L.last_leg)


def checkpoint_path(out: str | Path) -> Path:
    out = Path(out)
    return out.with_name(out.name + ".ckpt")


def _package_version() -> str:
    try:
        return importlib.metadata.version("blurnav")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def run_training_episode(
    env: BlurNavEnv, learner: SarsaLambda, seed: int, k: int, eps: float, families=(), seen=None
):
    """One learning episode; returns (time_s, return, success, steps, stops). With `families`
    (sim.generator.Family, a tuple of them) episode k's world is family k mod their number's
    world of the episode's seed. `seen`, a SEEN dict of [low, high] lists, is widened to every
    state the learner decided in."""
    s = episode_seed(seed, k)
    options = None if not families else {"scenario": generate(families[k % len(families)], s)}
    obs, _ = env.reset(seed=s, options=options)
    rng = _explore_rng(seed, k)
    learner.reset_traces()
    phi = learner.features(obs)
    a = learner.act(phi, rng, eps)
    ret, steps = 0.0, 0
    while True:
        if seen is not None:
            _widen(seen, obs)
        obs, r, terminated, truncated, info = env.step(a)
        ret += r
        steps += 1
        if terminated:
            learner.update(phi, a, r, phi, None)
            break
        phi_next = learner.features(obs)
        a_next = learner.act(phi_next, rng, eps)
        learner.update(phi, a, r, phi_next, a_next)  # truncation still bootstraps
        if truncated:
            break
        phi, a = phi_next, a_next
    return info["t"], ret, bool(info["at_goal"]), steps, info["stops"]


SEEN = {"d": 0, "phi": 1, "h": 2}
"""The features whose range seen in learning a policy artifact keeps ("seen"), by their index in
the observation."""


def _widen(seen: dict, obs) -> None:
    """`seen` (empty before the first state) widened to the state `obs`."""
    for name, i in SEEN.items():
        x = float(obs[i])
        lo, hi = seen.get(name, (x, x))
        seen[name] = [min(lo, x), max(hi, x)]


def train(
    cfg: Config,
    scenario: Scenario | Family | tuple[Family, ...],
    episodes: int,
    seed: int,
    out: str | Path,
    resume: bool = False,
    progress: bool = False,
    on_episode: Callable[[int], None] | None = None,
    runtime: str = "py",
    on_weights: Callable[[int, np.ndarray], None] | None = None,
) -> dict:
    """Train a policy and write its artifact to `out`. Returns the artifact document.

    A checkpoint `out.ckpt` is written every `learning.checkpoint_every` episodes and when the run
    is interrupted (KeyboardInterrupt); `resume=True` continues from it. `on_episode(k)` is called
    after episode k (tests use it to interrupt a run); `on_weights(k, W)` with the weights after
    episode k (a copy; `python -m research.iterates` averages them).
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    families = (scenario,) if isinstance(scenario, FAMILIES) else scenario
    if isinstance(families, tuple):  # a world per episode, drawn from the families in turn
        if not families or not all(isinstance(f, FAMILIES) for f in families):
            raise ValueError(f"train: expected a Scenario, a Family or Families, got {scenario!r}")
        env = BlurNavEnv(generate(families[0], episode_seed(seed, 0)), cfg, runtime=runtime)
    else:
        families = ()
        env = BlurNavEnv(scenario, cfg, runtime=runtime)
    grid = grid_of(cfg)
    learner = SarsaLambda(grid, len(cfg.policy.actions), cfg.learning_per_decision)
    run_id = {
        "seed": seed,
        "scenario": scenario_name(scenario),
        "config": content_hash(cfg.raw),
        "runtime": runtime,
        # the averaging window is the last episodes of *this* length: resuming a checkpoint
        # with another --episodes would divide a sum over another window (wrong weights)
        "episodes": episodes,
        "kernels": kernel_environment(),  # a run resumes under the kernels it began with
    }
    curve: dict[str, list] = {k: [] for k in CURVE_KEYS}
    seen: dict[str, list[float]] = {}  # the range of each SEEN feature, from the first state on
    n_avg = min(cfg.learning.average_last, episodes)  # the weights after these last episodes
    w_sum = np.zeros_like(learner.W)
    start = 0
    ckpt = checkpoint_path(out)
    if resume:
        if not ckpt.is_file():
            raise PolicyError(f"--resume: no checkpoint at {ckpt}")
        doc = load_artifact(ckpt, CHECKPOINT_FORMAT, CHECKPOINT_VERSION)
        was = doc["run"].get("episodes")
        if was != episodes and {**doc["run"], "episodes": episodes} == run_id:
            raise PolicyError(
                f"--resume: {ckpt} is of a run of {was} episodes; resume it with --episodes {was}"
            )
        was = doc["run"].get("kernels")
        if was != run_id["kernels"] and {**doc["run"], "kernels": run_id["kernels"]} == run_id:
            raise PolicyError(_kernels_differ(ckpt, was, run_id["kernels"]))
        if doc["run"] != run_id:
            raise PolicyError(f"--resume: {ckpt} is of another run ({doc['run']}, not {run_id})")
        start = doc.get("next_episode")
        if isinstance(start, bool) or not isinstance(start, int) or not 0 <= start < episodes:
            raise PolicyError(f"--resume: {ckpt}: next_episode must be in 0..{episodes - 1}")
        try:
            curve = {k: list(doc["curve"][k]) for k in CURVE_KEYS}
            seen = {name: [float(x) for x in doc["seen"][name]] for name in doc["seen"]}
            if set(seen) - set(SEEN) or any(len(v) != 2 for v in seen.values()):
                raise ValueError("seen names unknown features or is not [low, high]")
            learner.W = np.array(doc["weights"], dtype=float).reshape(learner.W.shape)
            w_sum = np.array(doc["weights_sum"], dtype=float).reshape(learner.W.shape)
        except (KeyError, TypeError, ValueError) as e:
            raise PolicyError(f"--resume: {ckpt} is not a sound checkpoint ({e})") from None
        if any(len(v) != start for v in curve.values()) or not (
            np.isfinite(learner.W).all() and np.isfinite(w_sum).all()
        ):
            raise PolicyError(
                f"--resume: {ckpt}: its curve and weights disagree with next_episode {start}"
            )

    def save_checkpoint(done: tuple) -> None:
        next_episode, W, W_sum, done_curve, done_seen = done
        write_artifact(
            {
                "format": CHECKPOINT_FORMAT,
                "format_version": CHECKPOINT_VERSION,
                "run": run_id,
                "next_episode": next_episode,
                "weights": W.tolist(),
                "weights_sum": W_sum.tolist(),
                "curve": done_curve,
                "seen": done_seen,
            },
            ckpt,
        )

    def finished(k: int) -> tuple:
        """The state after k whole episodes (copies): what a checkpoint holds. An interrupt in
        the middle of episode k saves the state at its start, so the resumed run learns episode
        k once, from the same weights, and ends byte-identical to an uninterrupted run."""
        return (
            k,
            learner.W.copy(),
            w_sum.copy(),
            {key: list(v) for key, v in curve.items()},
            {key: list(v) for key, v in seen.items()},
        )

    eps = cfg.learning.epsilon
    bar = tqdm(total=episodes, initial=start, desc="train", disable=not progress, leave=False)
    k = start
    done = finished(k)
    try:
        while k < episodes:
            t, ret, ok, steps, stops = run_training_episode(
                env, learner, seed, k, eps, families, seen
            )
            for key, v in zip(CURVE_KEYS, (t, ret, ok, steps, stops), strict=True):
                curve[key].append(round(v, 9) if isinstance(v, float) else v)
            if k + 1 > episodes - n_avg:
                w_sum += learner.W
            k += 1
            done = finished(k)  # one assignment: an interrupt before it keeps the previous one
            bar.update(1)
            if k % cfg.learning.checkpoint_every == 0 and k < episodes:
                save_checkpoint(done)
            if on_weights is not None:
                on_weights(k, learner.W.copy())
            if on_episode is not None:
                on_episode(k)
    except KeyboardInterrupt:
        save_checkpoint(done)
        raise
    finally:
        bar.close()
    artifact = {
        "format": LEARNED_FORMAT,
        "format_version": LEARNED_VERSION,
        "package_version": _package_version(),
        "scenario": scenario_name(scenario),
        "seed": seed,
        "episodes": episodes,
        "runtime": runtime,
        "actions": list(cfg.policy.actions),
        "rbf": {
            "counts": list(grid.counts),
            "d_range": list(grid.d_range),
            "h_range": list(grid.h_range),
            "width": grid.width,
        },
        "weights": (w_sum / n_avg if n_avg else learner.W).tolist(),
        "config": cfg.raw,
        "curve": curve,
        "seen": seen,
    }
    if families:  # the worlds it learned over, for compression and checks to draw from
        artifact["families"] = [dataclasses.asdict(f) for f in families]
    if n_avg:
        artifact["averaged_episodes"] = n_avg
    if cfg.learning.goal_distance != "waypoint":  # absent means eq. 7's distance
        artifact["rbf"]["goal_distance"] = cfg.learning.goal_distance
    if cfg.learning.last_leg:  # absent means the state (d, phi, h) alone
        artifact["rbf"]["last_leg"] = True
    if cfg.learning.room:  # absent means eq. 9's h
        artifact["rbf"]["room"] = True
    artifact["sha256"] = write_artifact(artifact, out)
    ckpt.unlink(missing_ok=True)
    return artifact


_SAME = (
    "actions",
    "rbf",
    "config",
    "episodes",
    "scenario",
    "families",
    "runtime",
    "averaged_episodes",
)
"""What the runs a policy averages must share: everything but the seed (and what it drew)."""


def average_policies(paths, out: str | Path) -> dict:
    """One learned policy whose weights are the mean of the learned policies at `paths`: runs
    that differ only in their seed (_SAME). Refused, with one PolicyError line and nothing
    written, for fewer than two, a seed twice, runs that differ otherwise, `out` among them, or
    a file that is not a sound learned policy. `seeds` names the runs, `averaged_runs` their
    hashes and `curves` their learning curves."""
    paths = [Path(p) for p in paths]
    if len(paths) < 2:
        raise PolicyError(f"average: needs at least two learned policies, got {len(paths)}")
    if any(os.path.realpath(out) == os.path.realpath(p) for p in paths):
        raise PolicyError(f"average: {out} is one of the policies averaged; name another output")
    weights = [LearnedPolicy.load(p).weights for p in paths]  # each a sound learned policy
    docs = [load_artifact(p, LEARNED_FORMAT, LEARNED_VERSION) for p in paths]
    first = docs[0]
    for p, d in zip(paths[1:], docs[1:], strict=True):
        for key in _SAME:
            if d.get(key) != first.get(key):
                raise PolicyError(f"average: {p} differs from {paths[0]} in {key!r}")
    seeds = [d.get("seed") for d in docs]
    for p, s, d in zip(paths, seeds, docs, strict=True):
        if s is None and isinstance(d.get("seeds"), list):
            raise PolicyError(
                f"average: {p} is already the mean of the runs of seeds {d['seeds']}; "
                "average the runs themselves"
            )
        if isinstance(s, bool) or not isinstance(s, int):
            raise PolicyError(f"average: {p} names no training seed (got {s!r})")
    if len(set(seeds)) != len(seeds):
        raise PolicyError(
            f"average: seed(s) {sorted({s for s in seeds if seeds.count(s) > 1})} "
            "twice; the runs must differ in their seed"
        )
    artifact = {k: v for k, v in first.items() if k not in ("seed", "curve", "sha256")}
    if all("seen" in d for d in docs):  # the union of the ranges the runs saw
        artifact["seen"] = {
            name: [min(d["seen"][name][0] for d in docs), max(d["seen"][name][1] for d in docs)]
            for name in SEEN
        }
    artifact.update(
        seeds=seeds,
        averaged_runs=[d["sha256"] for d in docs],
        weights=np.mean(weights, axis=0).tolist(),
        curves=[d["curve"] for d in docs],
    )
    artifact["sha256"] = write_artifact(artifact, out)
    return artifact


def _kernels_differ(where, was, now) -> str:
    def named(env):
        return " ".join(f"{k}={v!r}" for k, v in sorted(env.items())) if env else "none set"

    if was is None:  # written before runs recorded them
        return (
            f"{where} holds no record of the kernel variables it was learned under "
            "(trainer/kernels.py), so it cannot be resumed to its bytes; delete it to learn again"
        )
    return (
        f"{where} was learned under the kernel variables {named(was)}, this process has "
        f"{named(now)} (trainer/kernels.py): the run would end with other bytes; set them as they "
        "were to resume it, or delete it to learn again"
    )


KERNELS_FILE = "kernels.json"
"""In train_runs' folder: the kernel variables its runs were learned under."""


def _member_done(path: Path, run: dict) -> bool:
    """Whether `path` holds the finished run `run` (seed, worlds, config, episodes, runtime)."""
    if not path.is_file():
        return False
    try:
        doc = load_artifact(path, LEARNED_FORMAT, LEARNED_VERSION)
    except PolicyError:
        return False
    return all(doc.get(k) == v for k, v in run.items())


def train_runs(
    cfg: Config,
    scenario: Scenario | Family | tuple[Family, ...],
    episodes: int,
    seed: int,
    runs: int,
    out: str | Path,
    workdir: str | Path,
    workers: int = 1,
    runtime: str = "py",
) -> dict:
    """`runs` learning runs of seeds seed..seed+runs-1 (each written to `workdir`/seed-S.json,
    on `workers` processes) and their mean (average_policies) written to `out`. A run already
    finished with these inputs is kept, one interrupted resumes from its checkpoint, so running
    it again after an interruption ends byte-identical to an uninterrupted run."""
    if runs < 2:
        raise ValueError(f"train_runs: needs at least 2 runs to average, got {runs}")
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    seeds = list(range(seed, seed + runs))
    paths = [workdir / f"seed-{s}.json" for s in seeds]
    todo = []
    for s, p in zip(seeds, paths, strict=True):
        run = {
            "seed": s,
            "episodes": episodes,
            "scenario": scenario_name(scenario),
            "config": cfg.raw,
            "runtime": runtime,
        }
        if not _member_done(p, run):
            todo.append((s, p))
    # finished runs hold no kernels (their bytes are kept), so the folder names them: a run
    # learned under other kernels is not averaged with this process's
    kernels, record = kernel_environment(), workdir / KERNELS_FILE
    began = len(todo) < runs or any(checkpoint_path(p).is_file() for _, p in todo)
    if todo and began and record.is_file():
        was = load_json(record, "kernels")
        if was != kernels:
            raise PolicyError(_kernels_differ(f"{workdir}: its finished run", was, kernels))
    if todo:
        write_text_atomic(record, json.dumps(kernels, sort_keys=True) + "\n")

    def one(s: int, p: Path) -> None:
        train(cfg, scenario, episodes, s, p, checkpoint_path(p).is_file(), runtime=runtime)

    if workers <= 1 or len(todo) <= 1:
        for s, p in todo:
            one(s, p)
    else:
        from joblib import Parallel, delayed  # only with workers: its import costs a start

        Parallel(n_jobs=min(workers, len(todo)))(delayed(one)(s, p) for s, p in todo)
    return average_policies(paths, out)
