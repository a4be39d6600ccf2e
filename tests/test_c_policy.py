"""The generated policy header and the C lookup, against the Python cluster policy."""

import json
import math
import re
import shutil

import numpy as np
import pytest

from blurnav.runtime_py.cbuild import build_policy_module, compile_objects
from blurnav.runtime_py.policies.clusters import ClusterPolicy
from blurnav.trainer.cgen import policy_crc32, policy_header

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed")

ROOT = __import__("pathlib").Path(__file__).resolve().parent.parent
FIXTURE_JSON = ROOT / "tests" / "data" / "clusters_fixture.json"
FIXTURE_H = ROOT / "runtime_c" / "fixtures" / "nav_policy_data.h"
FIXTURE_CMD = (
    "blurnav header --clusters tests/data/clusters_fixture.json "
    "--out runtime_c/fixtures/nav_policy_data.h"
)


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    return build_policy_module(FIXTURE_H, tmp_path_factory.mktemp("cpol"))


@pytest.fixture(scope="module")
def py_policy():
    return ClusterPolicy.load(FIXTURE_JSON)


def _init(mod):
    p = mod.ffi.new("nav_policy_t *")
    return p, mod.lib.nav_policy_init(p)


def _lookup(mod, p, d, phi, h):
    v = mod.ffi.new("float *")
    status = mod.lib.nav_policy_lookup(p, d, phi, h, v)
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
        assert lib.lib.nav_policy_lookup(p, *bad, v) == lib.lib.NAV_E_NONFINITE
    assert p.rejected == 3 and v[0] == 7.0
    assert lib.lib.nav_policy_lookup(lib.ffi.NULL, 1.0, 0.0, -10.0, v) == lib.lib.NAV_E_ARG
    assert lib.lib.nav_policy_lookup(p, 1.0, 0.0, -10.0, lib.ffi.NULL) == lib.lib.NAV_E_ARG
    assert lib.lib.nav_policy_init(lib.ffi.NULL) == lib.lib.NAV_E_ARG


def _damaged(tmp_path, edit):
    text = FIXTURE_H.read_text()
    new = edit(text)
    assert new != text
    path = tmp_path / "nav_policy_data.h"
    path.write_text(new)
    return build_policy_module(path, tmp_path / "build")


def test_one_changed_byte_in_the_data_fails_init(tmp_path):
    mod = _damaged(tmp_path, lambda t: t.replace("{0.21f, 0.26f,", "{0.21f, 0.27f,"))
    p, status = _init(mod)
    assert status == mod.lib.NAV_E_CRC and p.ready == 0
    v = mod.ffi.new("float *")
    assert mod.lib.nav_policy_lookup(p, 1.0, 0.0, -10.0, v) == mod.lib.NAV_E_NOT_READY


def test_wrong_format_version_fails_init(tmp_path):
    mod = _damaged(tmp_path, lambda t: t.replace("FORMAT_VERSION 1u", "FORMAT_VERSION 2u"))
    p, status = _init(mod)
    assert status == mod.lib.NAV_E_VERSION and p.ready == 0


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
        f'#include "{FIXTURE_H}"\nfloat probe(void);\n'
        "float probe(void) { return nav_policy_velocity[0] + nav_policy_means[0][0]"
        " + nav_policy_offset[0] + nav_policy_scale[0]; }\n"
    )
    compile_objects([src], tmp_path)


def test_python_crc_equals_the_header_crc():
    doc = json.loads(FIXTURE_JSON.read_text())
    crc = policy_crc32(1, doc["offset"], doc["scale"], doc["means"], doc["velocities"])
    assert f"0x{crc:08X}u" in FIXTURE_H.read_text()
