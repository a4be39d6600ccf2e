"""results/ keeps summaries, not caches, its manifest matches the files kept, and the shipped
policy there was learned with the shipped config."""

import json
import subprocess
from pathlib import Path

from blurnav.trainer.config import load_config
from tools import manifest

ROOT = Path(__file__).resolve().parent.parent


def _tracked() -> list[Path]:
    out = subprocess.run(
        ["git", "ls-files", "results"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    return [ROOT / f for f in out]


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


def test_the_manifest_matches_the_kept_results():
    assert manifest.check() == [], "python -m tools.manifest rewrites it"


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
    doc = json.loads((ROOT / "results" / "policy_hallway.json").read_text())
    assert doc["config"] == json.loads(json.dumps(load_config().raw)), "make train compress"
