"""A check.json of one set as `blurnav check` writes it, for the probes that read make building's
check (test_oracle_building.py, test_leg_rule.py)."""

from blurnav.trainer.evaluate import run_many, scored_times


def check_of(cfg, scenario, seed, n, one_rule=None):
    """dual:-6 the set's best rule, run on seeds seed..seed+n-1 (C runtime); the one rule the
    spec `one_rule`, run the same way, or (None) a rule 1.2 x its time; the rule tuned apart
    1.1 x; the cluster policy 1.05 x the one rule."""
    seeds = list(range(seed, seed + n))
    specs = ["dual:-6"] + ([one_rule] if one_rule else [])
    t = {s: scored_times(run_many(cfg, scenario, s, seeds, runtime="c"), scenario) for s in specs}
    best = float(t["dual:-6"].mean())
    one = {"time_s": float(t[one_rule].mean()), "spec": one_rule} if one_rule else {}
    row = {
        "set": scenario.name,
        "dual": {"spec": "dual:-6", "time_s": best},
        "dual_apart": {"time_s": best * 1.1},
        "one_rule": {"time_s": best * 1.2, **one, "ratio": 1.05},
    }
    return {
        "clusters": "p.clusters.json",
        "seed": seed,
        "episodes": n,
        "groups": [
            {
                "verdicts": {
                    "clusters:p.clusters.json": {"rows": [row], "one_rule": one_rule or "dual:-6"}
                },
                "sets": [{"name": scenario.name, "times": {k: v.tolist() for k, v in t.items()}}],
            }
        ],
    }
