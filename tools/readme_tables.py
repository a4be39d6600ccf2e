"""The results tables of README.md and docs/results.md, made from the summaries under results/
(never typed by hand).

Each table stands in its file (WHERE) between `<!-- table:NAME -->` and `<!-- end:NAME -->`.
`python -m tools.readme_tables` prints them; `--write` puts them into their files; `--check`
exits 1 naming every table that differs from its summaries (tests/test_readme.py runs it).
"""

import argparse
import json
import re
import sys
from collections.abc import Callable
from pathlib import Path

from blurnav.trainer.reproduce import PAPER as REPRODUCE_PAPER

__all__ = ["TABLES", "check", "render", "write"]

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "results"
README = ROOT / "README.md"
DOCS_RESULTS = ROOT / "docs" / "results.md"

# The paper's figures (sec. 5): trainer.reproduce's, and those of sec. 5.6 and the ratios.
PAPER = {
    **REPRODUCE_PAPER,
    "constant": REPRODUCE_PAPER["best_constant"],
    "dual": REPRODUCE_PAPER["best_dual"],
    "clusters": (10.87, 0.70),
    "ratio_constant": 0.74,
    "ratio_dual": 0.81,
}
CELL_NAMES = {
    "density10": "10 /m²",
    "hallway": "40 /m², 8 m",
    "density70": "70 /m²",
    "length6": "6 m",
    "length4": "4 m",
    "length2": "2 m",
}


def _load(rel: str) -> dict:
    return json.loads((RESULTS / rel).read_text())


def _t(d: dict) -> str:
    """'11.17 ± 0.18' from a summary with time_mean_s and time_ci95_s."""
    ci = d.get("time_ci95_s")
    return f"{d['time_mean_s']:.2f} ± {ci:.2f}" if ci is not None else f"{d['time_mean_s']:.2f}"


def _p(x: tuple[float, float]) -> str:
    return f"{x[0]:.2f} ± {x[1]:.2f}"


def _welch(w: dict | None) -> str:
    if w is None:
        return "—"
    word = "significant" if w["significant"] else "not significant"
    return f"{word} (p = {w['p']:.2g})"


def building() -> list[str]:
    """The headline: the shipped cluster policy on the C runtime against the rules swept per
    world set, and against one threshold for every set (`make building`)."""
    doc = _load("building/check.json")
    label = f"clusters:{doc['clusters']}"
    hallway_only = "learned:results/policy_hallway.json"
    lines = [
        f"| world set ({doc['episodes']} episodes each, seeds {doc['seed']}..) | cluster policy, "
        "C runtime [s] | success | best dual-mode rule of the set | ratio (paired p) | "
        "ratio to the rule tuned on the other half (p) | ratio to the one rule | "
        "ratio to the hallway-only policy |",
        "|---|---|---|---|---|---|---|---|",
    ]
    notes = []
    for g in doc["groups"]:
        v = g["verdicts"][label]
        ref = {r["set"]: r for r in g.get("against", {}).get(hallway_only, [])}
        kind = "held out" if g["title"].startswith("held-out") else ""
        for row in v["rows"]:
            d, one = row["dual"], row.get("one_rule")
            r = ref.get(row["set"])
            lines.append(
                f"| {row['set']}{' (held out)' if kind else ''} | {row['time_s']:.2f} | "
                f"{row['success']:.0%} | `{d['spec']}` {d['time_s']:.2f} s | "
                f"{_bold(d)} ({d['p']:.2g}) | "
                + (f"{_bold(a)} ({a['p']:.2g}) | " if (a := row.get("dual_apart")) else "— | ")
                + (f"{one['ratio']:.3f} | " if one else "— | ")
                + (f"{r['ratio']:.3f} ({r['p']:.2g}) |" if r else "— |")
            )
        if v.get("one_rule"):
            notes.append(
                f"{'held-out families' if kind else 'learned-over families and scenarios'}: "
                f"one rule `{v['one_rule']}`, the policy {v['ratio_to_one_rule']:.3f} x its time "
                "(geometric mean), significantly slower than the set's rule on "
                f"{', '.join(v['slower_than_dual_on']) or 'none'}, than the rule tuned on the "
                f"other half on {', '.join(v.get('slower_than_dual_apart_on', [])) or 'none'}"
            )
    return lines + [""] + [f"- {n}" for n in notes]


def _bold(cmp: dict) -> str:
    """A ratio, in bold where the policy is significantly slower."""
    mark = "**" if cmp["slower"] else ""
    return f"{mark}{cmp['ratio']:.3f}{mark}"


def hallway() -> list[str]:
    """Fig. 7a/7c on hallway: the main policy against the swept baselines."""
    sweep = _load("sweep_hallway/sweep.json")
    learned, clusters = _load("eval_learned.json"), _load("eval_clusters.json")
    c, d = sweep["best_constant"], sweep["best_dual"]
    pc, pd, cd = _paired(learned, c), _paired(learned, d), _paired(clusters, d)
    return [
        "| policy (100 episodes, seeds 1..100) | ours [s] | success | paper [s] |",
        "|---|---|---|---|",
        f"| best constant (`{c['policy']}`) | {_t(c)} | {c['success_rate']:.0%} | "
        f"{_p(PAPER['constant'])} (1.0 m/s) |",
        f"| best dual-mode (`{d['policy']}`) | {_t(d)} | {d['success_rate']:.0%} | "
        f"{_p(PAPER['dual'])} (h = −2) |",
        f"| learned (the main policy) | {_t(learned)} | {learned['success_rate']:.0%} | "
        f"{_p(PAPER['learned'])} |",
        f"| **learned / best constant** | **{pc.ratio:.3f}** ({_pp(pc)}) | | "
        f"{PAPER['ratio_constant']} |",
        f"| **learned / best dual-mode** | **{pd.ratio:.3f}** ({_pp(pd)}) | | "
        f"{PAPER['ratio_dual']} |",
        f"| its cluster policy (sec. 4) | {_t(clusters)} | {clusters['success_rate']:.0%} | "
        f"{_p(PAPER['clusters'])} |",
        f"| **cluster policy / best dual-mode** | **{cd.ratio:.3f}** ({_pp(cd)}) | | — |",
    ]


def _paired(a: dict, b: dict):
    """Paired test of two evaluations over the same worlds (they must share seed and count)."""
    from blurnav.trainer.stats import paired

    if (a["seed"], a["episodes"]) != (b["seed"], b["episodes"]):
        raise ValueError(f"{a['policy']} and {b['policy']} ran on different worlds")
    return paired(a["times_s"], b["times_s"])


def _pp(r) -> str:
    """'paired p = 0.0005, Wilcoxon p = 5e-11'"""
    return f"paired p = {r.p:.2g}, Wilcoxon p = {r.p_wilcoxon:.2g}"


def compression() -> list[str]:
    """Section 5.6: the cluster policy beside the full one on the hallway's worlds 1..100 and
    101..200 (compression sampled the policy's own generated worlds), how many clusters were
    kept and why."""
    doc = _load("policy.clusters.json")
    learned, clusters = _load("eval_learned.json"), _load("eval_clusters.json")
    learned_h, clusters_h = _load("eval_learned_101.json"), _load("eval_clusters_101.json")
    sel = doc["selection"]
    v = ", ".join(f"{x:.2f}" for x in sorted(doc["velocities"]))
    r, rh = _paired(clusters, learned), _paired(clusters_h, learned_h)
    tried = ", ".join(f"{c['ratio']:.3f}" for c in sel["candidates"])
    ks = [c["clusters"] for c in sel["candidates"]]
    v0 = sel["validation_seed"]
    v1 = v0 + sel["validation_episodes"] - 1
    across = _load("compression.json")["rows"]

    def spread(rows) -> str:
        ratios, kept = [r["ratio"] for r in rows], [r["clusters"] for r in rows]
        return (
            f"K {min(kept)}..{max(kept)}; mean {sum(ratios) / len(ratios):.3f}, largest "
            f"{max(ratios):.3f}; success {min(r['success_clusters'] for r in rows):.0%}"
        )

    return [
        "| | ours | paper |",
        "|---|---|---|",
        f"| clusters kept | {len(doc['velocities'])} (≤ {sel['max_clusters']}, the fewest within "
        f"{100 * sel['tolerance']:g} % on worlds {v0}..{v1}; K = {ks[0]}..{ks[-1]} gave "
        f"{tried}) | 4 |",
        f"| cluster velocities [m/s] | {v} | 0.21, 0.26, 1, 1 |",
        f"| policy data (float32 lo, hi, offset, scale, means, velocities) | "
        f"{4 * (12 + 4 * len(doc['velocities']))} B | — |",
        f"| sampled and validated on | {doc['worlds'].split(':')[0]} "
        f"{doc['worlds'].split(':')[1] if ':' in doc['worlds'] else ''} | the hallway |",
        f"| time, cluster / full policy, hallway worlds 1..100 [s] | {_t(clusters)} / "
        f"{_t(learned)} | {_p(PAPER['clusters'])} / {_p(PAPER['learned'])} |",
        f"| **cluster / full**, hallway worlds 1..100 | **{r.ratio:.3f}** ({_pp(r)}) | 1.08 |",
        f"| time, cluster / full policy, hallway worlds 101..200 [s] | {_t(clusters_h)} / "
        f"{_t(learned_h)} | — |",
        f"| **cluster / full**, hallway worlds 101..200 | **{rh.ratio:.3f}** ({_pp(rh)}) | — |",
        f"| policies learned with seeds {across[0]['seed']}..{across[-1]['seed']} (`make "
        f"compression`): K kept, cluster / full on held-out worlds | {spread(across)} | — |",
        f"| the same policies, X-means alone (`--refine none`, the paper's) | "
        f"{spread(_load('compression_xmeans.json')['rows'])} | — |",
    ]


def _reproduction(rel: str) -> dict:
    return _load(rel)


def reproduction() -> list[str]:
    """Section 5 with K = 50 policies per cell: the paper's method and the shipped config."""
    a, b = (
        _reproduction("reproduce/reproduce.json"),
        _reproduction("reproduce_shipped/reproduce.json"),
    )
    rows = [
        f"| | paper's method (`make reproduce`, K = {a['policies']}) | shipped config "
        f"(`make reproduce-shipped`, K = {b['policies']}) | paper |",
        "|---|---|---|---|",
    ]

    def line(name, fa, fb, paper):
        rows.append(f"| {name} | {fa(a)} | {fb(b)} | {paper} |")

    f7 = lambda r, k: r["fig7"][k]  # noqa: E731
    line(
        "hallway: learned [s]",
        lambda r: _t(f7(r, "learned")),
        lambda r: _t(f7(r, "learned")),
        _p(PAPER["learned"]),
    )
    for key, label in (("best_constant", "constant"), ("best_dual", "dual")):
        line(
            f"hallway: best {'dual-mode' if label == 'dual' else 'constant'} [s]",
            lambda r, k=key: f"{_t(f7(r, k))} (`{f7(r, k)['policy']}`)",
            lambda r, k=key: f"{_t(f7(r, k))} (`{f7(r, k)['policy']}`)",
            _p(PAPER[label]),
        )
    for key, label, paper in (
        ("best_constant", "constant", 0.74),
        ("best_dual", "dual-mode", 0.81),
    ):
        ratio = lambda r, k=key: (  # noqa: E731
            f"**{f7(r, 'learned')['time_mean_s'] / f7(r, k)['time_mean_s']:.3f}**"
        )
        line(f"**learned / best {label}**", ratio, ratio, paper)
    for cell, title, paper in (
        ("multi", "Fig. 7b, `multi` (17 m, 4 waypoints)", "learned beats the best constant"),
        ("outdoor", "outdoor (30 m, 4 waypoints)", "fast constants get lost"),
    ):
        cell_text = lambda r, c=cell: (  # noqa: E731
            f"learned {_t(r[c]['learned'])} ({r[c]['learned']['success_rate']:.0%}), "
            f"`{r[c]['best_constant']['policy']}` {_t(r[c]['best_constant'])}"
        )
        line(title, cell_text, cell_text, paper)
    return rows


def _transfer(table: str, rel: str) -> list[str]:
    r = _load(rel)
    rows = [
        "| test cell | learned at 40 /m², 8 m [s] | learned at the test cell [s] | "
        "Welch (policy means) | "
        "paper: learned at 40, 8 m | paper: at the test cell |",
        "|---|---|---|---|---|---|",
    ]
    for cell, v in r[table].items():
        p1, p2 = PAPER[table][cell]
        rows.append(
            f"| {CELL_NAMES[cell]} | {_t(v['learned_at_8m_40'])} | {_t(v['learned_at_test'])} | "
            f"{_welch(v['welch'])} | {_p(p1)} | {_p(p2)} |"
        )
    return rows


def table1() -> list[str]:
    """Table 1 (landmark density), the shipped config's reproduction."""
    return _transfer("table1", "reproduce_shipped/reproduce.json")


def table2() -> list[str]:
    """Table 2 (path length), the shipped config's reproduction."""
    return _transfer("table2", "reproduce_shipped/reproduce.json")


def hil() -> list[str]:
    """The cluster policy as a CAN controller node against the same policy in process, with
    blurnav's own drives and with CiA 402 drives; the paired test is episode by episode."""
    from blurnav.trainer.stats import paired

    rows = [
        "| worlds | drives | `blurnav eval` (in process) [s] "
        "| `blurnav hil` (CAN, virtual bus) [s] "
        "| paired difference [s], p | frames / tick | controller faults |",
        "|---|---|---|---|---|---|---|",
    ]
    for seed, suffix, name, drives in (
        (1, "", "hil_clusters", "blurnav"),
        (101, "_101", "hil_clusters_101", "blurnav"),
        (101, "_101", "hil_cia402_101", "CiA 402"),
    ):
        e, h = _load(f"eval_clusters{suffix}.json"), _load(f"{name}.json")
        faults = sum(h["controller_faults"].values())
        r = paired(h["times_s"], e["times_s"])
        rows.append(
            f"| {seed}..{seed + 99} | {drives} | {_t(e)} ({e['success_rate']:.0%}) | {_t(h)} "
            f"({h['success_rate']:.0%}) | {r.mean_diff:+.2f} ± {r.ci95_diff:.2f}, {r.p:.2f} "
            f"| {h['frames_per_tick']:.2f} | {faults} |"
        )
    return rows


_PARITY = re.compile(
    r"^(\w+)\s+(\S+): worst relative difference x (\S+), P (\S+), h (\S+); "
    r"same landmarks fused: (\w+)$"
)


def parity() -> list[str]:
    """The C core against the Python runtime on the kept replays (python -m tools.parity)."""
    rows = [
        "| C build | replay | pose x | covariance P | entropy h | same landmarks fused |",
        "|---|---|---|---|---|---|",
    ]
    for line in (RESULTS / "parity.txt").read_text().splitlines():
        m = _PARITY.match(line)
        if m is None:
            raise ValueError(f"results/parity.txt: unexpected line {line!r}")
        build, replay, x, P, h, same = m.groups()
        rows.append(
            f"| {build} | `{replay}` | {x} | {P} | {h} | {'yes' if same == 'True' else 'NO'} |"
        )
    return rows


def _wall(s: float) -> str:
    return f"{s / 3600:.1f} h" if s >= 5400 else f"{s / 60:.0f} min"


def scaling() -> list[str]:
    """Ticks/s per worker and the efficiency per backend, and the projected wall time of a
    reproduction on N machines (python -m tools.scaling)."""
    d = _load("scaling.json")
    rows = ["| backend | ticks/s per worker | efficiency | busy efficiency |", "|---|---|---|---|"]
    from tools.scaling import BACKENDS

    for name in (n for n, _ in BACKENDS):
        r = d["runs"][name]
        rows.append(
            f"| {name} | {r['ticks_per_s_per_worker']:.0f} | {r['efficiency']:.2f} "
            f"| {r['busy_efficiency']:.2f} |"
        )
    cores = int(d["args"]["cores"])
    walls = dict(sorted(d["projection"]["wall_s"].items(), key=lambda kv: int(kv[0])))
    rows += [
        "",
        f"| `make reproduce` (K = {d['args']['target_policies']}) on N machines of {cores} "
        f"workers | " + " | ".join(f"N = {n}" for n in walls) + " |",
        "|---|" + "---|" * len(walls),
        "| projected wall time | " + " | ".join(_wall(s) for s in walls.values()) + " |",
    ]
    return rows


def sensitivity() -> list[str]:
    """Learned / best dual-mode (and / best constant) per sensor cell (python -m
    research.sensitivity), noise down, footprint across."""
    cells = _load("sensitivity/sensitivity.json")["cells"]
    noises = sorted({c["noise"] for c in cells})
    areas = sorted({c["area"] for c in cells}, reverse=True)
    at = {(c["noise"], c["area"]): c for c in cells}
    head = [f"{at[noises[0], a]['footprint_m2']:.2g} m² footprint" for a in areas]
    rows = [
        "| range, bearing noise | " + " | ".join(head) + " |",
        "|---|" + "---|" * len(areas),
    ]
    for n in noises:
        c0 = at[n, areas[0]]
        out = []
        for a in areas:
            v = at[n, a]["learned_vs"]
            out.append(
                f"{v['dual']['ratio']:.3f} × dual (p = {v['dual']['p']:.2g}), "
                f"{v['constant']['ratio']:.3f} × constant"
            )
        label = f"×{n:g}: {100 * c0['range_std_m']:.0f} cm, {c0['bearing_std_rad']:.2f} rad"
        rows.append(f"| {label} | " + " | ".join(out) + " |")
    return rows


TABLES: dict[str, Callable[[], list[str]]] = {
    "building": building,
    "hallway": hallway,
    "reproduction": reproduction,
    "table1": table1,
    "table2": table2,
    "compression": compression,
    "hil": hil,
    "parity": parity,
    "scaling": scaling,
    "sensitivity": sensitivity,
}


WHERE = {"reproduction": README}
"""The file each table stands in: the README's headline table; the others in docs/results.md."""


def where(name: str) -> Path:
    return WHERE.get(name, DOCS_RESULTS)


def render(name: str) -> str:
    return "\n".join(TABLES[name]()) + "\n"


def _block(name: str) -> re.Pattern:
    return re.compile(rf"(<!-- table:{name} -->\n)(.*?)(<!-- end:{name} -->)", re.S)


def check(text: str, path: Path = README) -> list[str]:
    """Names of the tables of `path` that are missing from `text` or differ from their
    summaries."""
    bad = []
    for name in TABLES:
        if where(name) != path:
            continue
        m = _block(name).search(text)
        if m is None or m.group(2) != render(name):
            bad.append(name)
    return bad


def write(text: str, path: Path = README) -> str:
    for name in TABLES:
        if where(name) != path:
            continue
        text, n = _block(name).subn(lambda m, k=name: m.group(1) + render(k) + m.group(3), text)
        if n != 1:
            raise SystemExit(f"{path.name}: no <!-- table:{name} --> ... <!-- end:{name} --> block")
    return text


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.readme_tables", description=__doc__)
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--write", action="store_true", help="put the tables into README.md")
    g.add_argument("--check", action="store_true", help="exit 1 if README.md's tables differ")
    args = ap.parse_args(argv)
    files = (README, DOCS_RESULTS)
    if args.write:
        for f in files:
            f.write_text(write(f.read_text(), f))
        return 0
    if args.check:
        bad = [(f, name) for f in files for name in check(f.read_text(), f)]
        for f, name in bad:
            print(f"{f.name}: table {name!r} differs from results/: run with --write")
        return 1 if bad else 0
    for name in TABLES:
        print(f"<!-- table:{name} -->\n{render(name)}<!-- end:{name} -->\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
