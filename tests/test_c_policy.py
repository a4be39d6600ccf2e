"""The generated policy header and the C lookup, against the Python cluster policy. The lookup
runs on the pip-built runtime (float, as on the target), the policy bound at run time; headers
are compiled by the tests only (strict flags, and under ASan + UBSan)."""

import json
import math
import re
import shutil
import subprocess

import numpy as np
import pytest

from blurnav.runtime_py.c_core import CClusterPolicy, CPolicyData, c_module
from blurnav.runtime_py.cbuild import C_DIR, compile_objects
from blurnav.runtime_py.policies.clusters import ClusterPolicy
from blurnav.trainer.cgen import HEADER_FORMAT_VERSION, policy_crc32, policy_header

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed")

ROOT = __import__("pathlib").Path(__file__).resolve().parent.parent
FIXTURE_JSON = ROOT / "tests" / "data" / "clusters_fixture.json"
FIXTURE_H = ROOT / "runtime_c" / "fixtures" / "nav_policy_data.h"
FIXTURE_CMD = (
    "blurnav header --clusters tests/data/clusters_fixture.json "
    "--out runtime_c/fixtures/nav_policy_data.h"
)


@pytest.fixture(scope="module")
def lib():
    return c_module(False)


@pytest.fixture(scope="module")
def py_policy():
    return ClusterPolicy.load(FIXTURE_JSON)


_KEEP = []  # the bound arrays outlive the test module


def _init(mod, data=None):
    if data is None:
        data = CPolicyData(mod, ClusterPolicy.load(FIXTURE_JSON))
        _KEEP.append(data)
    p = mod.ffi.new("nav_policy_t *")
    return p, mod.lib.nav_policy_init(p, data.data)


def _lookup(mod, p, d, phi, h, last=1):
    v = mod.ffi.new("float *")
    status = mod.lib.nav_policy_lookup(p, d, phi, h, last, v)
    return status, v[0]


def test_generator_reproduces_the_kept_fixture_byte_for_byte():
    doc = json.loads(FIXTURE_JSON.read_text())
    assert policy_header(doc, FIXTURE_CMD) == FIXTURE_H.read_text()


def test_crc_matches_zlib_and_the_c_implementation(lib):
    data = bytes(range(256)) * 3
    buf = lib.ffi.new("uint8_t[]", data)
    import zlib

    assert lib.lib.nav_crc32_update(0, buf, len(data)) == zlib.crc32(data)
    assert lib.lib.nav_crc32_update(0, lib.ffi.NULL, 0) == 0


def test_init_accepts_the_fixture(lib):
    p, status = _init(lib)
    assert status == lib.lib.NAV_OK and p.ready == 1 and p.count == 4


def test_lookup_equals_python_on_random_boundary_and_extreme_states(lib, py_policy):
    p, _ = _init(lib)
    rng = np.random.default_rng(0)
    states = np.column_stack(
        [
            rng.uniform(0, 9, 10000),
            rng.uniform(-math.pi, math.pi, 10000),
            rng.uniform(-16, -6, 10000),
        ]
    ).tolist()
    # boundaries of the discretization ranges, and far outside them
    for d in (0.0, 9.0, 1e-30, 1e6):
        for phi in (-math.pi, 0.0, math.pi):
            for h in (-16.0, -6.0, -1e4, 1e4):
                states.append([d, phi, h])
    # states exactly half-way between two cluster means (ties)
    m = py_policy.means / py_policy.scale + py_policy.offset
    for i in range(len(m)):
        for j in range(i + 1, len(m)):
            states.append(((m[i] + m[j]) / 2).tolist())
    seen = set()
    for d, phi, h in states:
        status, v = _lookup(lib, p, d, phi, h)
        assert status == lib.lib.NAV_OK
        d32, phi32, h32 = (float(np.float32(x)) for x in (d, phi, h))
        j = py_policy.nearest(d32, phi32, h32)
        assert v == py_policy.velocities[j], (d, phi, h)
        seen.add(j)
    assert seen == {0, 1, 2, 3}, "the random states reach every cluster"


def test_non_finite_inputs_are_rejected_and_counted(lib):
    p, _ = _init(lib)
    v = lib.ffi.new("float *", 7.0)
    for bad in ((math.nan, 0.0, -10.0), (1.0, math.inf, -10.0), (1.0, 0.0, -math.inf)):
        assert lib.lib.nav_policy_lookup(p, *bad, 1, v) == lib.lib.NAV_E_NONFINITE
    assert p.rejected == 3 and v[0] == 7.0
    assert lib.lib.nav_policy_lookup(lib.ffi.NULL, 1.0, 0.0, -10.0, 1, v) == lib.lib.NAV_E_ARG
    assert lib.lib.nav_policy_lookup(p, 1.0, 0.0, -10.0, 1, lib.ffi.NULL) == lib.lib.NAV_E_ARG
    assert lib.lib.nav_policy_init(lib.ffi.NULL, lib.ffi.NULL) == lib.lib.NAV_E_ARG


PROBE = """#include <stdio.h>
#include NAV_POLICY_DATA
int main(void)
{
    nav_policy_t p = {0};
    float v = 0.0f;
    nav_policy_data_t d = nav_policy_data;
    const nav_status_t st = nav_policy_init(&p, &d);
    d.count = 5u; /* a descriptor whose count disagrees with its arrays */
    printf("%s %s %d\\n", nav_status_name(st), nav_status_name(nav_policy_check(&d)),
           (int)nav_policy_lookup(&p, 1.0f, 0.0f, -10.0f, 1u, &v));
    return 0;
}
"""


def _probe(tmp_path, edit=lambda t: t):
    """The header (edited) in a program built with ASan + UBSan that binds it; returns
    (compiler result, program result or None)."""
    text = FIXTURE_H.read_text()
    header = tmp_path / "nav_policy_data.h"
    header.write_text(edit(text))
    (tmp_path / "probe.c").write_text(PROBE)
    exe = tmp_path / "probe"
    srcs = [C_DIR / "src" / f for f in ("nav_policy.c", "nav_crc32.c", "nav_status.c")]
    cmd = ["gcc", "-std=c99", "-O1", "-g", "-fsanitize=address,undefined",
           "-fno-sanitize-recover=all", f"-I{C_DIR / 'include'}", f'-DNAV_POLICY_DATA="{header}"',
           str(tmp_path / "probe.c"), *map(str, srcs), "-lm", "-o", str(exe)]  # fmt: skip
    built = subprocess.run(cmd, capture_output=True, text=True)
    if built.returncode != 0:
        return built, None
    return built, subprocess.run([str(exe)], capture_output=True, text=True, timeout=60)


def test_the_header_binds_and_a_count_disagreeing_with_the_arrays_is_refused_unread(tmp_path):
    built, run = _probe(tmp_path)
    assert built.returncode == 0, built.stderr
    assert run.returncode == 0 and run.stderr == "", run.stderr  # no sanitizer report
    assert run.stdout.split() == ["NAV_OK", "NAV_E_RANGE", "0"]


def test_an_edited_cluster_count_does_not_compile(tmp_path):
    for k in ("5u", "3u"):
        edit = f"NAV_POLICY_CLUSTERS {k}"
        built, run = _probe(tmp_path, lambda t, e=edit: t.replace("NAV_POLICY_CLUSTERS 4u", e))
        assert run is None and built.returncode != 0
        assert "nav_policy_means_check" in built.stderr, built.stderr


def test_one_changed_byte_in_the_data_fails_init(tmp_path, lib):
    built, run = _probe(tmp_path, lambda t: t.replace("{0.21f, 0.26f,", "{0.21f, 0.27f,"))
    assert run.returncode == 0 and run.stderr == "", run.stderr
    assert run.stdout.split() == ["NAV_E_CRC", "NAV_E_RANGE", str(lib.lib.NAV_E_NOT_READY)]


def test_wrong_format_version_fails_init(tmp_path, lib):
    old = f"    .version = {HEADER_FORMAT_VERSION}u,"
    built, run = _probe(
        tmp_path, lambda t: t.replace(old, old.replace(f"{HEADER_FORMAT_VERSION}u", "1u"))
    )
    assert run.returncode == 0 and run.stderr == "", run.stderr
    assert run.stdout.split()[:1] == ["NAV_E_VERSION"]


def test_the_c_lookup_of_a_policy_bound_at_run_time_equals_python(py_policy):
    c = CClusterPolicy(py_policy)
    rng = np.random.default_rng(1)
    from blurnav.runtime_py.features import Features

    states = rng.uniform([0, -3, -16], [9, 3, -6], (500, 3))
    for d, phi, h in states:
        f = Features(d=d, phi=phi, h=h)
        assert c(f) == py_policy(f)


def test_status_names_line_up_with_the_enum(lib):
    text = (ROOT / "runtime_c" / "include" / "nav_status.h").read_text()
    names = re.findall(r"^\s*(NAV_[A-Z_]+) = (\d+),", text, re.M)
    assert len(names) == lib.lib.NAV_STATUS_COUNT
    for name, value in names:
        assert getattr(lib.lib, name) == int(value)
        assert lib.ffi.string(lib.lib.nav_status_name(int(value))).decode() == name
    assert lib.ffi.string(lib.lib.nav_status_name(99)).decode() == "NAV_E_UNKNOWN"


def test_header_compiles_alone_with_warnings_as_errors(tmp_path):
    src = tmp_path / "probe.c"
    src.write_text(
        f'#include "{FIXTURE_H}"\nconst nav_policy_data_t *probe(void);\n'
        "const nav_policy_data_t *probe(void) { return &nav_policy_data; }\n"
    )
    compile_objects([src], tmp_path)


def test_two_headers_of_different_names_in_one_program(tmp_path):
    """`blurnav header --name`: two policies compiled into one program, each bound in turn."""
    doc = json.loads(FIXTURE_JSON.read_text())
    other = dict(doc, velocities=[0.5, 0.6, 0.7, 0.8])
    for name, d in (("pol_a", doc), ("pol_b", other)):
        text = policy_header(d, "test", guard=name.upper() + "_H", prefix=name)
        (tmp_path / f"{name}.h").write_text(text)
    src = tmp_path / "two.c"
    src.write_text(
        '#include <stdio.h>\n#include "pol_a.h"\n#include "pol_b.h"\nint main(void)\n{\n'
        "    nav_policy_t a, b;\n    float va = 0.0f, vb = 0.0f;\n"
        "    if (nav_policy_init(&a, &pol_a_data) != NAV_OK || "
        "nav_policy_init(&b, &pol_b_data) != NAV_OK) {\n        return 1;\n    }\n"
        "    (void)nav_policy_lookup(&a, 8.0f, 0.0f, -9.0f, 1u, &va);\n"
        "    (void)nav_policy_lookup(&b, 8.0f, 0.0f, -9.0f, 1u, &vb);\n"
        '    printf("%.9g %.9g\\n", (double)va, (double)vb);\n    return 0;\n}\n'
    )
    objs = compile_objects([src, *(C_DIR / "src" / f for f in ("nav_policy.c", "nav_crc32.c"))],
                           tmp_path, includes=[tmp_path])  # fmt: skip
    exe = tmp_path / "two"
    subprocess.run(["gcc", *map(str, objs), "-lm", "-o", str(exe)], check=True)
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()
    j = ClusterPolicy.load(FIXTURE_JSON).nearest(8.0, 0.0, -9.0)
    assert [float(np.float32(x)) for x in out] == [
        float(np.float32(doc["velocities"][j])),
        float(np.float32(other["velocities"][j])),
    ]


def test_python_crc_equals_the_header_crc():
    doc = json.loads(FIXTURE_JSON.read_text())
    keys = ("lo", "hi", "offset", "scale", "means", "velocities")
    crc = policy_crc32(HEADER_FORMAT_VERSION, 0, 4, *(doc[k] for k in keys))
    assert f"0x{crc:08X}u" in FIXTURE_H.read_text()


def _edge_policy() -> ClusterPolicy:
    """Two clusters alike in d and h: a slow one whose heading mean sits just above -pi
    (normalized 0.02), a fast one at phi = 0 (normalized 0.5); the fixture's scales."""
    fx = ClusterPolicy.load(FIXTURE_JSON)
    means = [[0.5, 0.02, 0.5], [0.5, 0.5, 0.5]]
    return ClusterPolicy(fx.offset, fx.scale, means, [0.25, 1.0])


@pytest.mark.parametrize("phi", [math.pi, math.pi - 0.05, -math.pi, -math.pi + 0.05])
def test_phi_near_plus_and_minus_pi_takes_the_cluster_across_the_seam(phi):
    """At phi = pi - 0.05 the slow cluster (mean at -pi + 0.13 rad) is 0.18 rad away round the
    circle and the fast one (phi = 0) 3.09 rad: both lookups, Python and C, take the slow one,
    as the learner's RBF grid (periodic in phi) would. Measured linearly, the fast one would win."""
    from blurnav.runtime_py.features import Features

    policy = _edge_policy()
    f = Features(d=4.5, phi=phi, h=-11.0)
    assert policy(f) == 0.25
    assert CClusterPolicy(policy)(f) == 0.25
    if phi > 0:  # the case the wrap decides: linearly, the fast mean is the nearer
        n = (np.float32(phi) - policy.offset[1]) * policy.scale[1]
        assert abs(n - 0.02) > abs(n - 0.5)


def test_the_periodic_lookup_equals_python_all_round_the_circle():
    """Random states over the whole heading range against means near both ends of it: C and
    Python take the same cluster, and both sides of the seam are reached."""
    from blurnav.runtime_py.features import Features

    fx = ClusterPolicy.load(FIXTURE_JSON)
    rng = np.random.default_rng(2)
    means = np.column_stack(
        [rng.uniform(0, 1, 6), [0.0, 0.01, 0.3, 0.7, 0.99, 1.0], rng.uniform(0, 1, 6)]
    )
    policy = ClusterPolicy(fx.offset, fx.scale, means, np.linspace(0.2, 1.2, 6))
    c = CClusterPolicy(policy)
    seen = set()
    for d, phi, h in rng.uniform([0, -math.pi, -16], [9, math.pi, -6], (3000, 3)):
        f = Features(d=float(d), phi=float(phi), h=float(h))
        v = c(f)
        assert v == policy(f), (d, phi, h)
        seen.add(v)
    assert len(seen) == 6


def _two_set_policy(room: bool = False) -> ClusterPolicy:
    """Six clusters in two sets, the first two serving the destination's leg, clamped to the
    fixture's ranges."""
    fx = ClusterPolicy.load(FIXTURE_JSON)
    rng = np.random.default_rng(3)
    means = rng.uniform(0, 1, (6, 3))
    return ClusterPolicy(
        fx.offset, fx.scale, means, [0.1, 1.0, 0.2, 0.3, 0.4, 1.0],
        lo=fx.lo, hi=fx.hi, last_count=2, room=room,
    )  # fmt: skip


def test_the_last_leg_sets_and_the_clamp_look_up_alike_in_c_and_python():
    """A two-set policy (learning.last_leg): states of the destination's leg reach only its
    clusters, the others only theirs, in C as in Python; states far past the learned ranges
    (d to 1 km, h to +-1e4 nats) look up as at the ranges' edges in both."""
    from blurnav.runtime_py.features import Features

    policy = _two_set_policy()
    c = CClusterPolicy(policy)
    rng = np.random.default_rng(4)
    picked = {True: set(), False: set()}
    for d, phi, h in rng.uniform([-5, -math.pi, -40], [1000, math.pi, 1e4], (4000, 3)):
        for last in (True, False):
            f = Features(d=float(d), phi=float(phi), h=float(h), last=last)
            assert c(f) == policy(f), (d, phi, h, last)
            j = policy.nearest(f.d, f.phi, f.h, last)
            picked[last].add(j)
            edge = Features(
                d=float(np.clip(d, policy.lo[0], policy.hi[0])),
                phi=f.phi,
                h=float(np.clip(h, policy.lo[2], policy.hi[2])),
                last=last,
            )
            assert policy.nearest(edge.d, edge.phi, edge.h, last) == j
    assert picked[True] == {0, 1} and picked[False] == {2, 3, 4, 5}


HOSTILE = {
    "a NaN velocity": ("velocity", 0, math.nan),
    "a negative velocity": ("velocity", 1, -1.0),
    "a zero velocity": ("velocity", 1, 0.0),
    "a velocity over the limit": ("velocity", 2, 10.5),
    "a zero scale": ("scale", 0, 0.0),
    "a NaN scale": ("scale", 2, math.nan),
    "a negative scale": ("scale", 1, -0.1),
    "an infinite mean": ("means", 4, math.inf),
    "a NaN offset": ("offset", 1, math.nan),
    "lo not below hi": ("lo", 0, 9.0),
    "an infinite hi": ("hi", 2, math.inf),
}


@pytest.mark.parametrize("case", sorted(HOSTILE))
def test_crc_valid_hostile_numbers_are_refused_and_change_nothing(lib, case):
    """The CRC says the data arrived as written, not that they make sense: a descriptor whose
    CRC is recomputed over a NaN, negative or out-of-range number is refused (NAV_E_RANGE), and
    the nav_policy_t it was to be bound to is left byte for byte as it was."""
    array, index, value = HOSTILE[case]
    data = CPolicyData(lib, ClusterPolicy.load(FIXTURE_JSON))
    _KEEP.append(data)
    d = data.data
    getattr(d, array)[index] = value
    d.crc32 = lib.lib.nav_policy_data_crc(d)
    p = lib.ffi.new("nav_policy_t *")
    lib.ffi.memmove(p, b"\xa5" * lib.ffi.sizeof("nav_policy_t"), lib.ffi.sizeof("nav_policy_t"))
    before = bytes(lib.ffi.buffer(p))
    assert lib.lib.nav_policy_check(d) == lib.lib.NAV_E_RANGE
    assert lib.lib.nav_policy_init(p, d) == lib.lib.NAV_E_RANGE
    assert bytes(lib.ffi.buffer(p)) == before


@pytest.mark.parametrize("features, last_count", [(4, 4), (1, 0), (1, 4), (0, 3), (3, 5)], ids=str)
def test_unknown_features_and_a_last_count_the_flags_do_not_allow_are_refused(
    lib, features, last_count
):
    """An unknown feature bit, a last-leg set that is empty or holds every cluster, a last
    count without the flag, one past the count: NAV_E_RANGE, before the CRC is read."""
    data = CPolicyData(lib, ClusterPolicy.load(FIXTURE_JSON))
    _KEEP.append(data)
    d = data.data
    d.features, d.last_count = features, last_count
    d.crc32 = lib.lib.nav_policy_data_crc(d)
    assert lib.lib.nav_policy_check(d) == lib.lib.NAV_E_RANGE
    d.features, d.last_count = 0, 4
    d.crc32 = lib.lib.nav_policy_data_crc(d)
    assert lib.lib.nav_policy_check(d) == lib.lib.NAV_OK
