"""A rule as a cluster policy (trainer.rules, `blurnav header --rule`): the lookup, in Python and
in C, drives as the rule does; so do whole episodes on the C runtime and as a CAN node; the header
compiles and names the rule; what is not a board rule is refused with one line."""

import json

import numpy as np
import pytest

from blurnav.runtime_py.c_core import CClusterPolicy
from blurnav.runtime_py.cbuild import compile_objects
from blurnav.runtime_py.features import Features
from blurnav.runtime_py.policies import PolicyError, parse_policy
from blurnav.runtime_py.policies.artifact import write_artifact
from blurnav.runtime_py.policies.clusters import ClusterPolicy
from blurnav.sim.generator import generate, load_family
from blurnav.sim.scenario import load_scenario
from blurnav.trainer.cli import main
from blurnav.trainer.config import load_config
from blurnav.trainer.loop import run_episode
from blurnav.trainer.rules import rule_clusters

BUILDING = "configs/building.toml"


def _policy(tmp_path, spec, cfg) -> ClusterPolicy:
    doc = rule_clusters(spec, cfg.policy, cfg.learning.room)
    write_artifact(doc, tmp_path / "rule.json")
    return ClusterPolicy.load(tmp_path / "rule.json")


@pytest.mark.parametrize("spec", ["dual:-6.4", "dual:-8", "dual:-5.2", "constant:0.4"])
def test_the_lookup_in_python_and_in_c_drives_as_the_rule(tmp_path, spec):
    cfg = load_config(BUILDING)
    rule, py = parse_policy(spec, cfg.policy), _policy(tmp_path, spec, cfg)
    c = CClusterPolicy(py)
    threshold = float(spec.split(":")[1])
    near = threshold + np.array([-1e-3, -1e-5, 1e-5, 1e-3])
    hs = np.concatenate([np.linspace(-14.0, -1.0, 1301), near])
    differ = []
    for h in hs:
        for d, phi in ((0.0, 0.0), (7.5, -3.1), (60.0, 3.14159)):
            for last in (False, True):
                f = Features(d=d, phi=phi, h=float(h), last=last)
                assert py(f) == c(f), (spec, d, phi, h, last)  # the same float32 lookup
                if py(f) != pytest.approx(rule(f)):
                    differ.append(float(h))
    # they part only within float32's resolution of the threshold (h and H rounded to float32)
    assert all(abs(h - threshold) < 1e-6 for h in differ), differ


@pytest.mark.parametrize(
    "config, worlds",
    [
        ("configs/blurnav.toml", lambda: [load_scenario("hallway"), load_scenario("outdoor")]),
        (BUILDING, lambda: [generate(load_family(f), s) for f, s in (("building", 3001),
                                                                     ("grounds", 3002))]),
    ],
)  # fmt: skip
def test_episodes_on_the_c_runtime_are_the_rules_own(tmp_path, config, worlds):
    cfg = load_config(config)
    for spec in ("dual:-6.4", "constant:0.4"):
        rule, policy = parse_policy(spec, cfg.policy), _policy(tmp_path, spec, cfg)
        for w in worlds():
            for seed in (1, 2):
                a = run_episode(cfg, w, policy, seed, runtime="c")
                b = run_episode(cfg, w, rule, seed, runtime="c")
                assert (a.outcome, a.time_s, a.decisions) == (b.outcome, b.time_s, b.decisions)


def test_the_can_node_runs_the_rule(tmp_path):
    from blurnav.trainer.hil import run_hil_episode

    cfg = load_config(BUILDING)
    world = generate(load_family("building"), 3003)
    policy = _policy(tmp_path, "dual:-6.4", cfg)
    r = run_hil_episode(cfg, world, policy, 1)
    e = run_episode(cfg, world, policy, 1, runtime="c")
    assert r.success and e.success and abs(r.time_s - e.time_s) / e.time_s < 0.1


def test_blurnav_header_writes_the_rules_header_and_policy(tmp_path, capsys):
    h, j = tmp_path / "rule.h", tmp_path / "rule.json"
    argv = ["header", "--rule", "dual:-6.4", "--config", BUILDING, "--out", str(h)]
    assert main([*argv, "--clusters-out", str(j)]) == 0
    text, doc = h.read_text(), json.loads(j.read_text())
    assert "that drives as the rule dual:-6.4" in text and doc["sha256"] in text
    assert doc["room"] is True and len(doc["velocities"]) == 2
    src = tmp_path / "probe.c"
    src.write_text(
        f'#include "{h}"\nconst nav_policy_data_t *probe(void);\n'
        "const nav_policy_data_t *probe(void) { return &nav_policy_data; }\n"
    )
    compile_objects([src], tmp_path)  # warnings as errors
    capsys.readouterr()
    assert main(["eval", "--policy", f"clusters:{j}", "--config", BUILDING, "--episodes", "1",
                 "--scenario", "hallway_2m", "--runtime", "c"]) == 0  # fmt: skip


@pytest.mark.parametrize(
    "argv, msg",
    [
        (["--rule", "learned:results/policy.json"], "a rule for the board is dual:H or constant:V"),
        (["--rule", "dual:x"], "'x' is not a number"),
        (["--rule", "dual:-6", "--clusters", "results/policy.clusters.json"], "one policy"),
        (["--clusters-out", "x.json"], "give --rule too"),
        (["--rule", "dual:-6", "--clusters-out", "/dev/null"], "is a device"),
    ],
)
def test_what_is_not_a_board_rule_is_one_clear_error(tmp_path, capsys, argv, msg):
    assert main(["header", *argv, "--out", str(tmp_path / "x.h")]) == 2
    err = capsys.readouterr().err
    assert msg in err and err.count("\n") == 1 and list(tmp_path.iterdir()) == []


def test_one_file_named_by_two_outputs_is_refused_before_anything_is_written(tmp_path, capsys):
    h = tmp_path / "x.h"
    argv = ["header", "--rule", "dual:-6", "--out", str(h), "--params", str(h)]
    assert main(argv) == 2
    assert "--out names it too" in capsys.readouterr().err and list(tmp_path.iterdir()) == []


def test_a_learned_kind_is_refused_by_the_function_too():
    with pytest.raises(PolicyError, match="dual:H or constant:V"):
        rule_clusters("learned:results/policy.json", load_config().policy, False)
