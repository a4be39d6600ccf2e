"""Build runtime_c in place for the tests and benchmarks: our C with the strict flags, then a
cffi (API mode) module linking those objects. cffi's own wrapper is compiled with relaxed flags:
it is not our code. (Issue D replaces this with an extension that pip builds.)"""

import hashlib
import importlib.util
import subprocess
import sys
from pathlib import Path

import cffi

ROOT = Path(__file__).resolve().parent.parent
__all__ = ["build_policy_module", "build_runtime_module", "build_ukf_module", "compile_objects"]
C_DIR = ROOT / "runtime_c"
STRICT = [
    "-std=c99",
    "-Wall",
    "-Wextra",
    "-Wpedantic",
    "-Wconversion",
    "-Wdouble-promotion",
    "-Werror",
    "-ffp-contract=off",
    "-O2",
    "-fPIC",
]

STATUS_CDEF = """
typedef enum nav_status {
    NAV_OK, NAV_E_ARG, NAV_E_NONFINITE, NAV_E_CRC, NAV_E_VERSION, NAV_E_NOT_READY, NAV_E_NUMERIC,
    NAV_E_RANGE, NAV_STATUS_COUNT, ...
} nav_status_t;
const char *nav_status_name(nav_status_t status);
"""

POLICY_CDEF = (
    STATUS_CDEF
    + """
typedef struct nav_policy { uint32_t count; uint32_t ready; uint32_t rejected; ...; } nav_policy_t;
nav_status_t nav_policy_init(nav_policy_t *self);
nav_status_t nav_policy_lookup(nav_policy_t *self, float d, float phi, float h, float *v_target);
uint32_t nav_crc32_update(uint32_t crc, const uint8_t *data, size_t len);
"""
)


def compile_objects(sources, out_dir: Path, defines=(), flags=STRICT) -> list[Path]:
    """gcc each source to an object with `flags`; raises CalledProcessError with gcc's output."""
    objs = []
    for src in sources:
        obj = out_dir / (Path(src).stem + ".o")
        cmd = ["gcc", *flags, f"-I{C_DIR / 'include'}", *defines, "-c", str(src), "-o", str(obj)]
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode != 0:
            raise subprocess.CalledProcessError(p.returncode, cmd, p.stdout, p.stderr)
        objs.append(obj)
    return objs


def _compile_and_load(ffi, name: str, out_dir: Path):
    lib_path = ffi.compile(tmpdir=str(out_dir), verbose=False)
    spec = importlib.util.spec_from_file_location(name, lib_path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def build_policy_module(header: Path, out_dir: Path):
    """A cffi module of nav_policy + nav_crc32 + nav_status built against `header`."""
    header = Path(header).resolve()
    tag = hashlib.sha256(header.read_bytes() + str(header).encode()).hexdigest()[:12]
    name = f"_nav_policy_{tag}"
    out_dir.mkdir(parents=True, exist_ok=True)
    srcs = [C_DIR / "src" / f for f in ("nav_policy.c", "nav_crc32.c", "nav_status.c")]
    objs = compile_objects(srcs, out_dir, [f'-DNAV_POLICY_DATA="{header}"'])
    ffi = cffi.FFI()
    ffi.cdef(POLICY_CDEF)
    ffi.set_source(
        name,
        '#include "nav_policy.h"\n#include "nav_crc32.h"\n',
        include_dirs=[str(C_DIR / "include")],
        extra_objects=[str(o) for o in objs],
    )
    return _compile_and_load(ffi, name, out_dir)


UKF_CDEF = (
    STATUS_CDEF
    + """
typedef struct nav_ukf_params {
    REAL alpha, beta, kappa, wheel_noise_rel, wheel_noise_abs, yaw_noise_per_m;
    REAL range_std, bearing_std, wheel_base, gate_chi2;
    uint32_t max_observations;
} nav_ukf_params_t;
typedef struct nav_obs { REAL lx, ly, range, bearing; } nav_obs_t;
typedef struct nav_ukf {
    REAL x[3]; REAL P[9];
    uint32_t ready, last_fused, rejected_nonfinite, rejected_range, cholesky_failures;
    uint32_t rejected_gate, repairs, rejected_numeric;
    ...;
} nav_ukf_t;
nav_status_t nav_ukf_init(nav_ukf_t *self, const nav_ukf_params_t *params, const REAL x0[3],
                          const REAL P0[9]);
nav_status_t nav_ukf_predict(nav_ukf_t *self, REAL d_left, REAL d_right);
nav_status_t nav_ukf_update(nav_ukf_t *self, const nav_obs_t *obs, uint32_t n);
nav_status_t nav_ukf_entropy(const nav_ukf_t *self, REAL *h);
typedef struct nav_controller_params {
    REAL k_heading, max_turn_rate, hold_radius, wheel_base, camera_offset, max_wheel_speed;
} nav_controller_params_t;
typedef struct nav_wheel_cmd { REAL v, omega, v_left, v_right; } nav_wheel_cmd_t;
nav_status_t nav_steer(const nav_controller_params_t *p, REAL phi, REAL d, REAL v_target,
                       int final_goal, nav_wheel_cmd_t *out);
"""
)


def build_ukf_module(out_dir: Path, double: bool):
    """A cffi module of nav_ukf and nav_controller built with the double (parity) or float
    (target) scalar."""
    real = "double" if double else "float"
    name = f"_nav_ukf_{real}"
    out_dir.mkdir(parents=True, exist_ok=True)
    defines = ["-DNAV_REAL_DOUBLE"] if double else []
    srcs = [C_DIR / "src" / f for f in ("nav_ukf.c", "nav_controller.c", "nav_status.c")]
    objs = compile_objects(srcs, out_dir, defines)
    ffi = cffi.FFI()
    ffi.cdef(UKF_CDEF.replace("REAL", real))
    ffi.set_source(
        name,
        '#include "nav_ukf.h"\n#include "nav_controller.h"\n',
        include_dirs=[str(C_DIR / "include")],
        define_macros=[("NAV_REAL_DOUBLE", "1")] if double else [],
        extra_objects=[str(o) for o in objs],
    )
    return _compile_and_load(ffi, name, out_dir)


RUNTIME_CDEF = """
typedef struct nav_runtime_params {
    nav_ukf_params_t ukf;
    nav_controller_params_t controller;
    REAL waypoint_reach;
    uint32_t decision_ticks;
} nav_runtime_params_t;
typedef struct nav_runtime {
    nav_ukf_t ukf;
    uint32_t n_waypoints, goal_index, ticks;
    REAL d, phi, h;
    float v_target;
    uint32_t ready;
    ...;
} nav_runtime_t;
nav_status_t nav_runtime_init(nav_runtime_t *self, const nav_runtime_params_t *params,
                              const REAL (*waypoints)[2], uint32_t n_waypoints,
                              const REAL x0[3], const REAL P0[9]);
nav_status_t nav_runtime_step(nav_runtime_t *self, REAL d_left, REAL d_right,
                              const nav_obs_t *obs, uint32_t n_obs, nav_wheel_cmd_t *cmd);
"""


def build_runtime_module(header: Path, out_dir: Path, double: bool = True):
    """A cffi module of the whole runtime (nav_runtime and everything it uses) against the
    policy `header`."""
    header = Path(header).resolve()
    real = "double" if double else "float"
    tag = hashlib.sha256(header.read_bytes() + str(header).encode()).hexdigest()[:12]
    name = f"_nav_runtime_{real}_{tag}"
    out_dir.mkdir(parents=True, exist_ok=True)
    defines = [f'-DNAV_POLICY_DATA="{header}"'] + (["-DNAV_REAL_DOUBLE"] if double else [])
    srcs = sorted((C_DIR / "src").glob("*.c"))
    objs = compile_objects(srcs, out_dir, defines)
    ffi = cffi.FFI()
    ffi.cdef((UKF_CDEF + RUNTIME_CDEF).replace("REAL", real))
    ffi.set_source(
        name,
        '#include "nav_runtime.h"\n',
        include_dirs=[str(C_DIR / "include")],
        define_macros=[("NAV_REAL_DOUBLE", "1")] if double else [],
        extra_objects=[str(o) for o in objs],
    )
    return _compile_and_load(ffi, name, out_dir)
