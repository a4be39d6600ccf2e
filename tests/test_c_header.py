"""runtime_c/include/nav.h, the one header a firmware includes: it declares the whole API, its
version is the package's, its static assertion fails when its condition does, and the API
compiles as C++ (g++ -std=c++17 -Wall -Wextra -Werror) and links against the C objects."""

import re
import shutil
import subprocess
import tomllib
from pathlib import Path

import pytest

from blurnav.runtime_py.cbuild import C_DIR, can_codec

ROOT = Path(__file__).resolve().parent.parent
INCLUDE = C_DIR / "include"

CXX = r"""
#include "nav.h"
#include <cstdio>

NAV_STATIC_ASSERT(sizeof(nav_can_frame_t) >= 13, frame_holds_id_length_and_data);

int main()
{
    nav_policy_t p = nav_policy_t();
    float v = 7.0f;
    const nav_status_t st = nav_policy_lookup(&p, 1.0f, 0.0f, -10.0f, 1u, &v);
    std::printf("%s %s %s\n", NAV_VERSION_STRING, nav_status_name(st),
                nav_status_name(nav_policy_init(&p, nullptr)));
    return st == NAV_E_NOT_READY && v == 7.0f ? 0 : 1;
}
"""


def test_the_header_version_is_the_packages():
    text = (INCLUDE / "nav.h").read_text()
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert f'#define NAV_VERSION_STRING "{version}"' in text
    parts = [
        re.search(rf"#define NAV_VERSION_{k} (\d+)", text)[1] for k in ("MAJOR", "MINOR", "PATCH")
    ]
    assert ".".join(parts) == version


def test_it_includes_every_public_header():
    text = (INCLUDE / "nav.h").read_text()
    for h in INCLUDE.glob("nav_*.h"):
        assert f'#include "{h.name}"' in text, h.name


@pytest.mark.skipif(shutil.which("g++") is None, reason="g++ is not installed")
def test_the_api_compiles_as_cxx17_and_links_to_the_c_objects(tmp_path):
    codec = can_codec()
    objs = []
    for src in [*sorted((C_DIR / "src").glob("*.c")), codec / "nav_can.c"]:
        o = tmp_path / (src.stem + ".o")
        subprocess.run(
            ["gcc", *(C_DIR / "strict.flags").read_text().split(), "-O2", f"-I{INCLUDE}",
             f"-I{codec}", "-c", str(src), "-o", str(o)],
            check=True,
        )  # fmt: skip
        objs.append(str(o))
    (tmp_path / "t.cpp").write_text(CXX)
    exe = tmp_path / "t"
    built = subprocess.run(
        ["g++", "-std=c++17", "-Wall", "-Wextra", "-Wpedantic", "-Werror", f"-I{INCLUDE}",
         f"-I{codec}", str(tmp_path / "t.cpp"), *objs, "-lm", "-o", str(exe)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert built.returncode == 0, built.stderr
    out = subprocess.run([str(exe)], capture_output=True, text=True, timeout=30)
    assert out.returncode == 0 and out.stdout.split() == ["0.2.0", "NAV_E_NOT_READY", "NAV_E_ARG"]


@pytest.mark.parametrize("std, compiler", [("c99", "gcc"), ("c11", "gcc"), ("c++17", "g++")])
def test_the_static_assertion_fails_the_build_when_its_condition_is_false(tmp_path, std, compiler):
    if shutil.which(compiler) is None:
        pytest.skip(f"{compiler} is not installed")
    src = tmp_path / ("t.cpp" if "+" in std else "t.c")
    src.write_text('#include "nav.h"\nNAV_STATIC_ASSERT(sizeof(uint32_t) == 4, word);\n'
                   "NAV_STATIC_ASSERT(sizeof(uint32_t) == 3, three_byte_words);\n")  # fmt: skip
    r = subprocess.run(
        [compiler, f"-std={std}", f"-I{INCLUDE}", f"-I{can_codec()}", "-c", str(src), "-o",
         str(tmp_path / "t.o")],
        capture_output=True, text=True,
    )  # fmt: skip
    assert r.returncode != 0 and "three_byte_words" in r.stderr, r.stderr


def test_the_generated_parameter_header_binds_by_name_not_by_position(tmp_path):
    """nav_params.h (blurnav header --params, for the firmware and the SocketCAN program)
    built against a copy of the headers whose nav_ukf_params_t has alpha and beta swapped and
    whose nav_controller_params_t has its fields reversed: every value still lands in its own
    field. A positional initializer compiled as well, with the values swapped."""
    from blurnav.trainer.cgen import params_header
    from blurnav.trainer.config import load_config

    cfg = load_config()
    inc = tmp_path / "include"
    shutil.copytree(INCLUDE, inc)
    ukf = (inc / "nav_ukf.h").read_text()
    assert "nav_real_t alpha, beta, kappa;" in ukf
    (inc / "nav_ukf.h").write_text(ukf.replace("alpha, beta, kappa;", "beta, alpha, kappa;"))
    ctl = (inc / "nav_controller.h").read_text()
    body = re.search(r"typedef struct nav_controller_params \{\n(.*?)\n\}", ctl, re.S)
    lines = body.group(1).splitlines()
    (inc / "nav_controller.h").write_text(ctl.replace(body.group(1), "\n".join(lines[::-1])))
    (tmp_path / "nav_params.h").write_text(params_header(cfg))
    src = tmp_path / "p.c"
    src.write_text(
        '#include <stdio.h>\n#include "nav_params.h"\nint main(void) {\n'
        '  printf("%.9g %.9g %.9g %.9g\\n", (double)fw_params.ukf.alpha,'
        " (double)fw_params.ukf.beta, (double)fw_params.controller.k_heading,"
        " (double)fw_params.controller.max_wheel_speed);\n"
        "  return 0;\n}\n"
    )
    exe = tmp_path / "p"
    fixture = C_DIR / "fixtures" / "nav_policy_data.h"
    subprocess.run(
        ["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", f"-I{tmp_path}", f"-I{inc}",
         f"-I{can_codec()}", f'-DNAV_POLICY_DATA="{fixture}"', str(src), "-o", str(exe)],
        check=True, capture_output=True, text=True,
    )  # fmt: skip
    got = [float(x) for x in subprocess.run([str(exe)], capture_output=True, text=True,
                                            check=True).stdout.split()]  # fmt: skip
    want = [
        cfg.filter.alpha,
        cfg.filter.beta,
        cfg.controller.k_heading,
        cfg.geometry.max_wheel_speed,
    ]
    assert got == pytest.approx(want, rel=1e-6)


def test_blurnav_header_params_writes_the_node_parameters_a_board_program_takes(tmp_path):
    """`blurnav header --params` (the installed tool, no developer script): the header it writes
    gives nav_node_params_default() the config's values, a --set override, and with --drives the
    CiA 402 profile and the drive file's node ids; the banner names the command."""
    from blurnav.trainer.cli import main
    from blurnav.trainer.config import load_config, load_drives

    cfg, drives = load_config(), load_drives("configs/drives/cia402.toml")
    fixture = C_DIR / "fixtures" / "nav_policy_data.h"
    src = tmp_path / "p.c"
    src.write_text(
        '#include <stdio.h>\n#include "nav_params.h"\nint main(void) {\n'
        "  nav_node_params_t p;\n  nav_node_params_default(&p);\n"
        '  printf("%.9g %.9g %u %d %u\\n", (double)p.runtime.ukf.alpha,'
        " (double)p.runtime.controller.k_heading, (unsigned)p.feedback_timeout_ticks,"
        " (int)p.motor_profile, (unsigned)p.cia402.node_id[1]);\n"
        "  return 0;\n}\n"
    )
    got = {}
    for name, extra in (("blurnav", []), ("cia402", ["--drives", "configs/drives/cia402.toml"])):
        out = tmp_path / name / "nav_params.h"
        out.parent.mkdir()
        assert main(["header", "--params", str(out), "--set", "filter.alpha=0.5", *extra]) == 0
        banner = out.read_text().splitlines()[0]
        assert f"blurnav header --params {out}" in banner and ("--drives" in banner) == bool(extra)
        exe = out.parent / "p"
        subprocess.run(
            ["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", f"-I{out.parent}", f"-I{INCLUDE}",
             f"-I{can_codec()}", f'-DNAV_POLICY_DATA="{fixture}"', str(src), "-o", str(exe)],
            check=True, capture_output=True, text=True,
        )  # fmt: skip
        got[name] = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    alpha, k, timeout, profile, _ = got["blurnav"].split()
    assert (float(alpha), int(timeout), int(profile)) == (0.5, cfg.can.feedback_timeout_ticks, 0)
    assert float(k) == pytest.approx(cfg.controller.k_heading, rel=1e-6)
    *_, profile, right = got["cia402"].split()
    assert (int(profile), int(right)) == (1, drives.right_node)
    assert main(["header", "--drives", "configs/drives/cia402.toml"]) == 2  # --params missing


def test_the_cffi_declarations_are_the_headers_and_a_drift_is_named(tmp_path):
    """runtime_py/cbuild.py's cffi declarations against the public headers (pycparser over
    nav.h preprocessed): none differs in either scalar build. In a copy of the headers where
    nav_policy_lookup takes h as a double, nav_e2e_crc's data ID is 32-bit and
    nav_node_window_complete is gone, exactly those three are named (cffi's API mode would have
    converted the first two silently)."""
    from blurnav.runtime_py.cbuild import cdef_mismatches

    assert cdef_mismatches() == [] and cdef_mismatches(double=True) == []
    inc = tmp_path / "include"
    shutil.copytree(INCLUDE, inc)
    edits = {
        "nav_policy.h": ("float phi, float h, uint32_t last", "float phi, double h, uint32_t last"),
        "nav_e2e.h": ("nav_e2e_crc(uint16_t data_id", "nav_e2e_crc(uint32_t data_id"),
        "nav_node.h": ("int nav_node_window_complete(const nav_node_t *self);", ""),
    }
    for name, (old, new) in edits.items():
        text = (inc / name).read_text()
        assert old in text
        (inc / name).write_text(text.replace(old, new))
    found = cdef_mismatches(inc)
    assert [m.split(":")[0] for m in found] == [
        "nav_e2e_crc", "nav_node_window_complete", "nav_policy_lookup",
    ], found  # fmt: skip
    assert "double h" not in found[2] and "double" in found[2]  # the types, without names
