import math

import numpy as np
import pytest
from scipy import stats

from blurnav.runtime_py.policies import PolicyError, parse_policy
from blurnav.runtime_py.policies.clusters import ClusterPolicy
from blurnav.trainer.compress import compress
from blurnav.trainer.config import load_config
from blurnav.trainer.train import train
from blurnav.trainer.xmeans import bic, xmeans


@pytest.mark.parametrize("k", [2, 3, 5, 8])
def test_xmeans_finds_k_separated_blobs(k):
    rng = np.random.default_rng(k)
    centres = rng.uniform(0, 10, size=(k, 4))
    while min(np.linalg.norm(a - b) for i, a in enumerate(centres) for b in centres[i + 1 :]) < 3:
        centres = rng.uniform(0, 10, size=(k, 4))
    X = np.concatenate([c + rng.normal(0, 0.3, size=(150, 4)) for c in centres])
    assert len(xmeans(X, seed=1).centres) == k


def test_xmeans_keeps_one_blob_whole():
    X = np.random.default_rng(0).normal(size=(500, 4))
    assert len(xmeans(X, seed=0).centres) == 1


def test_xmeans_is_seeded_and_survives_duplicates():
    rng = np.random.default_rng(3)
    X = np.concatenate(
        [c + rng.normal(0, 0.2, (100, 3)) for c in ((0, 0, 0), (4, 0, 0), (0, 4, 0))]
    )
    a, b = xmeans(X, seed=5), xmeans(X, seed=5)
    assert np.array_equal(a.centres, b.centres) and np.array_equal(a.labels, b.labels)
    dup = np.repeat(np.array([[0.0, 0, 0], [1, 1, 1]]), 40, axis=0)
    r = xmeans(dup, seed=0)
    assert len(r.centres) == 2 and math.isfinite(r.bic)


def test_bic_matches_a_direct_computation():
    rng = np.random.default_rng(1)
    X = np.concatenate([rng.normal(0, 1, (7, 2)), rng.normal(5, 1, (5, 2))])
    labels = np.array([0] * 7 + [1] * 5)
    centres = np.array([X[:7].mean(0), X[7:].mean(0)])
    R, M, K = 12, 2, 2
    s2 = sum(np.sum((X[labels == j] - centres[j]) ** 2) for j in range(K)) / (M * (R - K))
    direct = sum(
        math.log(np.sum(labels == labels[i]) / R)
        + stats.multivariate_normal(centres[labels[i]], s2 * np.eye(M)).logpdf(X[i])
        for i in range(R)
    )
    direct -= (K - 1 + K * M + 1) / 2 * math.log(R)
    assert bic(X, labels, centres) == pytest.approx(direct, rel=1e-12)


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
        w: compress(cfg, hallway, learned, tmp_path / f"{w}.json", None, "x", 3, v_weight=w)[0]
        for w in (0.5, 4.0)
    }
    assert docs[0.5]["v_weight"] == 0.5 and docs[4.0]["v_weight"] == 4.0
    assert docs[0.5]["means"] != docs[4.0]["means"]
