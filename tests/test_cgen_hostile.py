"""Hostile cluster files: whatever an edited file holds, the header generator writes only
validated numbers and tokens into C, and the loader refuses exactly what the generator refuses
(one validation, runtime_py.policies.clusters.cluster_data), each with one line."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from blurnav.runtime_py.policies.artifact import content_hash
from blurnav.runtime_py.policies.base import PolicyError
from blurnav.runtime_py.policies.clusters import ClusterPolicy
from blurnav.trainer.cgen import policy_header

FIXTURE = Path(__file__).parent / "data" / "clusters_fixture.json"
GOOD = json.loads(FIXTURE.read_text())
CMD = "blurnav header --clusters x.json --out x.h"


def _edited(**changes) -> dict:
    doc = {**GOOD, **changes}
    doc["sha256"] = content_hash(doc)  # an attacker recomputes the hash: it proves no origin
    return doc


HOSTILE = {
    "comment terminator in the source hash": {"source_policy_sha256": "*/ int pwned = 1; /*"},
    "newline and a directive in the source hash": {"source_policy_sha256": "a\n#include </etc/x>"},
    "65 clusters": {"means": [[0.1, 0.2, 0.3]] * 65, "velocities": [1.0] * 65},
    "no cluster": {"means": [], "velocities": []},
    "a string for a number": {"velocities": ["1.0);\n#define X", *GOOD["velocities"][1:]]},
    "a boolean for a number": {"offset": [True, 0.0, 0.0]},
    "null for a number": {"scale": [None, 1.0, 1.0]},
    "a velocity beyond float32": {"velocities": [1e39, *GOOD["velocities"][1:]]},
    "a negative velocity": {"velocities": [-0.5, *GOOD["velocities"][1:]]},
    "four offsets": {"offset": [0.0, 0.0, 0.0, 0.0]},
    "a mean with two numbers": {"means": [[0.1, 0.2], *GOOD["means"][1:]]},
    "a zero scale": {"scale": [0.0, 1.0, 1.0]},
    "a negative scale": {"scale": [1.0, -1.0, 1.0]},
    "a velocity of 1e30 m/s": {"velocities": [1e30, *GOOD["velocities"][1:]]},
    "a velocity past 10 m/s": {"velocities": [10.5, *GOOD["velocities"][1:]]},
    "a tiny velocity beyond float32": {"velocities": [1e-50, *GOOD["velocities"][1:]]},
    "lo above hi": {"lo": [10.0, -3.0, -16.0]},
    "no lo": {"lo": None},
    "a last count of every cluster": {"last_count": 4},
    "a last count of zero": {"last_count": 0},
    "a last count that is true": {"last_count": True},
    "a room that is a string": {"room": "yes"},
    "a nested list for a number": {"offset": [[0.0], 0.0, 0.0]},
}


@pytest.mark.parametrize("name", sorted(HOSTILE))
def test_the_generator_refuses_a_hostile_file_with_one_line(name):
    doc = _edited(**HOSTILE[name])
    with pytest.raises(ValueError) as e:
        policy_header(doc, CMD)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("name", sorted(k for k in HOSTILE if "hash" not in k))
def test_the_loader_refuses_what_the_generator_refuses(name, tmp_path):
    path = tmp_path / "c.json"
    path.write_text(json.dumps(_edited(**HOSTILE[name])))
    with pytest.raises(PolicyError, match=str(path)) as e:
        ClusterPolicy.load(path)
    assert "\n" not in str(e.value)


def test_nan_in_the_data_is_refused_by_the_generator_too():
    doc = {**GOOD, "means": [[float("nan"), 0.0, 0.0], *GOOD["means"][1:]]}
    with pytest.raises(ValueError, match="not a finite float32"):
        policy_header(doc, CMD)


@pytest.mark.parametrize("command", ["x */ int y; /*", "x\n#define Y", "x\r\ny"])
def test_a_hostile_command_line_is_refused(command):
    with pytest.raises(ValueError, match="printable"):
        policy_header(GOOD, command)


def test_the_good_file_still_makes_its_header():
    text = policy_header(GOOD, CMD)
    assert f"cluster policy sha256 {GOOD['sha256']}" in text


def test_blurnav_header_says_one_line_on_a_hostile_file(tmp_path):
    path = tmp_path / "c.json"
    path.write_text(json.dumps(_edited(source_policy_sha256="*/ int pwned; /*")))
    out = tmp_path / "x.h"
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "blurnav.trainer.cli",
            "header",
            "--clusters",
            str(path),
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 2 and not out.exists()
    assert len(p.stderr.strip().splitlines()) == 1 and "64 hex digits" in p.stderr


@pytest.mark.parametrize("prefix", ["nav_policy_max", "nav_policy_f"])
def test_a_name_prefix_that_makes_a_name_of_the_runtime_header_is_refused(prefix):
    """`--name nav_policy_max` would define NAV_POLICY_MAX_CLUSTERS, nav_policy.h's own macro,
    and fail -Werror; every generated name is checked against the header's."""
    if prefix == "nav_policy_f":  # makes NAV_POLICY_F_CLUSTERS: not the header's, accepted
        assert "NAV_POLICY_F_CLUSTERS" in policy_header(GOOD, CMD, prefix=prefix)
        return
    with pytest.raises(ValueError, match="NAV_POLICY_MAX_CLUSTERS, a name of nav_policy.h"):
        policy_header(GOOD, CMD, prefix=prefix)
