"""results/ keeps summaries, not caches, its manifest matches the files kept, the shipped
policy there was learned with the shipped config, and it never crawls while localized because a
state lies beyond the ranges it learned over."""

import json
import subprocess
from pathlib import Path

import pytest

from blurnav.trainer.config import load_config
from tools import manifest

ROOT = Path(__file__).resolve().parent.parent


def _tracked() -> list[Path]:
    out = subprocess.run(
        ["git", "ls-files", "results"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    return [ROOT / f for f in out]


@pytest.mark.repo
def test_results_are_summaries_not_caches():
    files = _tracked()
    assert 0 < len(files) <= 150
    assert sum(f.stat().st_size for f in files) <= 3 * 2**20
    caches = [
        f
        for f in files
        if f.suffix in (".zip", ".pt", ".ckpt")
        or {"policies", "evals", "runs", "cache"} & set(f.relative_to(ROOT).parts)
    ]
    assert caches == []


@pytest.mark.repo
def test_the_manifest_matches_the_kept_results():
    assert manifest.check() == [], "python -m tools.manifest rewrites it"


@pytest.mark.repo
def test_a_changed_result_shows_in_the_manifest(tmp_path, monkeypatch):
    (tmp_path / "a.json").write_text("{}\n")
    monkeypatch.setattr(manifest, "RESULTS", tmp_path)
    monkeypatch.setattr(manifest, "MANIFEST", tmp_path / "MANIFEST.sha256")
    manifest.main([])
    assert manifest.check() == []
    (tmp_path / "a.json").write_text('{"x": 1}\n')
    assert len(manifest.check()) == 2  # the old line and the new one


def test_the_shipped_policy_was_learned_with_the_shipped_config():
    # a config key added or changed without `make train compress` leaves the tracked policy
    # stale: a fresh clone's main job would rewrite it
    doc = json.loads((ROOT / "results" / "policy.json").read_text())
    building = load_config(ROOT / "configs" / "building.toml")
    assert doc["config"] == json.loads(json.dumps(building.raw)), "make train compress"
    clusters = json.loads((ROOT / "results" / "policy.clusters.json").read_text())
    assert clusters["source_policy_sha256"] == doc["sha256"], "make compress"
    # the hallway-only reference of the headline table: learned with configs/blurnav.toml
    ref = json.loads((ROOT / "results" / "policy_hallway.json").read_text())
    assert ref["config"] == json.loads(json.dumps(load_config().raw))


SHIPPED = ("learned:results/policy.json", "clusters:results/policy.clusters.json")


@pytest.mark.parametrize("spec", SHIPPED)
def test_the_shipped_policy_never_crawls_while_localized_beyond_its_learned_range(spec):
    """Far beyond the goal distances learned over (9 m, the hallway's, to 100 m), heading for
    the destination or a corner, at the entropies of a well localized robot (h from the bottom
    of the learned range to -11.5 nats, against the room): never the two slowest actions. The
    hallway policy of earlier releases, learned on goal distances up to 8 m, fails this: it
    crawls at 0.2 m/s there (with `learned:results/policy_hallway.json` in SHIPPED it fails). The
    cluster policy runs on the C lookup, as on the board."""
    from blurnav.runtime_py.c_core import CClusterPolicy
    from blurnav.runtime_py.features import Features
    from blurnav.runtime_py.policies import parse_policy

    cfg = load_config(ROOT / "configs" / "building.toml")
    kind, _, path = spec.partition(":")
    policy = parse_policy(f"{kind}:{ROOT / path}", cfg.policy)
    if kind == "clusters":
        policy = CClusterPolicy(policy)
    crawl = sorted(cfg.policy.actions)[1]
    slow = []
    for d in (9.0, 12.0, 20.0, 40.0, 100.0):
        for phi in (-0.3, 0.0, 0.3):
            for h in (-13.5, -12.5, -11.5):
                for last in (True, False):
                    v = policy(Features(d=d, phi=phi, h=h, last=last))
                    if v <= crawl:
                        slow.append((d, phi, h, last, v))
    assert slow == [], f"{len(slow)} localized states far from the goal crawl, e.g. {slow[:3]}"
