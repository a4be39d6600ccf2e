"""Which worlds a command runs on: a shipped or user scenario, generated families, or, by default,
the worlds the policy file says it learned over."""

from pathlib import Path

from blurnav.protocol.inputs import load_json
from blurnav.sim.generator import Family, family_from_dict, load_family
from blurnav.sim.scenario import SCENARIO_DIR, Scenario, load_scenario

__all__ = ["policy_worlds", "resolve_worlds"]


def policy_worlds(path: str | Path) -> tuple[Scenario | tuple[Family, ...], str]:
    """The worlds a learned or cluster policy file learned over, and where that was read: its
    "families" (the generated worlds' ranges, as learned), else its shipped scenario by name,
    else the hallway."""
    try:
        doc = load_json(path, "policy")
    except (OSError, ValueError):
        doc = {}  # the policy's own loader says what is wrong with it
    doc = doc if isinstance(doc, dict) else {}
    fams = doc.get("families")
    if isinstance(fams, list) and fams:
        worlds = tuple(family_from_dict(f, f"{path}: families[{i}]") for i, f in enumerate(fams))
        return worlds, f"the families {'+'.join(f.name for f in worlds)} it learned over"
    name = doc.get("scenario")
    if isinstance(name, str) and (SCENARIO_DIR / f"{name}.toml").is_file():
        return load_scenario(name), f"the scenario {name} it learned in"
    return load_scenario("hallway"), "the hallway (the file names no worlds it learned over)"


def resolve_worlds(scenario=None, family=None, policy=None):
    """(worlds, a line saying which): --scenario, else --family, else the policy file's own."""
    if scenario is not None:
        s = load_scenario(scenario)
        return s, f"the scenario {s.name}"
    if family:
        fams = tuple(load_family(f) for f in family)
        return fams, f"the families {'+'.join(f.name for f in fams)}"
    if policy is not None:
        return policy_worlds(policy)
    return load_scenario("hallway"), "the hallway"
