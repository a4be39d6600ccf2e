"""The folders are the architecture: imports flow one way, with no cycle, and the installed
distribution claims no generic top-level name."""

import ast
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

pytestmark = pytest.mark.repo

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("sim", "protocol", "runtime_py", "trainer")
"""Folder X is the sub-package blurnav.X."""


def _modules() -> dict[str, Path]:
    mods = {}
    for pkg in PACKAGES:
        for p in (ROOT / pkg).rglob("*.py"):
            rel = p.relative_to(ROOT).with_suffix("")
            parts = list(rel.parts)
            if parts[-1] == "__init__":
                parts.pop()
            mods["blurnav." + ".".join(parts)] = p
    return mods


def _imports(path: Path) -> set[str]:
    """Every module a file imports, at top level or inside a function."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
            out |= {f"{node.module}.{a.name}" for a in node.names}
    return out


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    return {m: {i for i in _imports(p) if i in mods and i != m} for m, p in mods.items()}


def _layer(mod: str) -> str:
    return mod.split(".")[1]


FORBIDDEN = {
    "sim": {"runtime_py", "trainer"},
    "protocol": {"sim", "runtime_py", "trainer"},
    "runtime_py": {"sim", "trainer"},
    "trainer": set(),
}


def test_imports_flow_one_way():
    bad = [
        f"{m} imports {i}"
        for m, deps in _graph().items()
        for i in deps
        if _layer(i) in FORBIDDEN[_layer(m)]
    ]
    assert bad == []
    # and nothing of the product imports the tools or the probes
    for m, p in _modules().items():
        assert not any(i.split(".")[0] in ("tools", "research") for i in _imports(p)), m


def test_the_checker_sees_a_forbidden_import(tmp_path):
    """The test above would catch sim importing the runtime (as sim/can_nodes.py once did)."""
    f = tmp_path / "bad.py"
    f.write_text("def f():\n    from blurnav.runtime_py.params import FilterParams\n")
    assert "blurnav.runtime_py.params" in _imports(f)


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """A module-level import cycle, ignoring a package's __init__ importing its own modules
    (Python loads a package before its modules, which is not a dependency back)."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for d in sorted(graph.get(m, ())):
            if d.startswith(m + "."):
                continue  # the package's own modules
            if state.get(d) == 1:
                return stack[stack.index(d) :] + [d]
            if state.get(d) is None and (c := visit(d)):
                return c
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if state.get(m) is None and (c := visit(m)):
            return c
    return None


def test_no_import_cycle():
    assert _cycle(_graph()) is None


def test_the_cycle_finder_finds_one():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"p": {"p.x"}, "p.x": {"p.y"}, "p.y": set()}) is None


def test_probes_register_no_policy_kind_globally():
    from blurnav.runtime_py import policies

    before = dict(policies.KINDS)
    import research.frontier  # noqa: F401
    import research.oracle  # noqa: F401

    assert dict(policies.KINDS) == before
    assert not hasattr(policies, "register_policy_kind")


@pytest.mark.slow
def test_the_wheel_installs_only_the_blurnav_namespace(tmp_path):
    """`pip wheel .` (the same build as `pip install .`): every module is under blurnav/."""
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(tmp_path),
            str(ROOT),
        ],
        check=True,
        capture_output=True,
    )
    (wheel,) = tmp_path.glob("blurnav-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
    assert tops == {"blurnav"}, tops
    assert "blurnav/protocol/blurnav.dbc" in names
    assert any(n.startswith("blurnav/runtime_py/_nav_core_d") for n in names)
    assert any(n.startswith("blurnav/sim/_world_tick") for n in names)
