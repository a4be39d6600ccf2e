"""cffi (API mode) builds of runtime_c: our C compiled with the strict flags, then a cffi module
linking those objects. cffi's own wrapper is compiled with relaxed flags: it is not our code.

The whole C runtime (UKF, controller, policy lookup, the tick, the CAN node with its E2E
protection, CiA 402 master and the cantools codec of protocol/blurnav.dbc) is an extension that
pip builds with blurnav (`setup.py` -> `core_ffi_double`, `core_ffi_float` here):
`runtime_py._nav_core_d` and `runtime_py._nav_core_f`. `make venv` runs that install;
`runtime_py.c_core` loads it and refuses a stale one. The policy is data bound at run time (a
nav_policy_data_t filled from a cluster file, `runtime_py.c_core.CPolicyData`), so no tool
compiles C at run time. `build_ukf_module` makes the tests' scratch builds of the filter.

This file is also executed on its own by cffi's setuptools hook, so it imports nothing of
blurnav.
"""

import hashlib
import importlib.util
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the builders import cffi when they run: loading the built core needs none of it
    import cffi

ROOT = Path(__file__).resolve().parent.parent
__all__ = [
    "CORE_MODULES",
    "STRICT",
    "STRICT_WARNINGS",
    "build_ukf_module",
    "can_codec",
    "compile_objects",
    "core_ffi_double",
    "core_ffi_float",
    "core_includes",
    "core_source_hash",
    "core_sources",
    "real_defines",
    "UKF_SOURCES",
]
C_DIR = ROOT / "runtime_c"
STRICT_WARNINGS = (C_DIR / "strict.flags").read_text().split()
"""The strict flags of every build of the runtime's own C (host, cffi, firmware, tests): the one
source, runtime_c/strict.flags, which the Makefile reads too."""
STRICT = [*STRICT_WARNINGS, "-O2", "-fPIC"]

STATUS_CDEF = """
typedef enum nav_status {
    NAV_OK, NAV_E_ARG, NAV_E_NONFINITE, NAV_E_CRC, NAV_E_VERSION, NAV_E_NOT_READY, NAV_E_NUMERIC,
    NAV_E_RANGE, NAV_E_TIMEOUT, NAV_E_BUSY, NAV_E_STALE, NAV_STATUS_COUNT, ...
} nav_status_t;
const char *nav_status_name(nav_status_t status);
"""

POLICY_CDEF = """
#define NAV_POLICY_EXPECTED_VERSION ...
#define NAV_POLICY_MAX_CLUSTERS ...
#define NAV_POLICY_F_LAST ...
#define NAV_POLICY_F_ROOM ...
typedef struct nav_policy_data {
    uint32_t version; uint32_t features; uint32_t count; uint32_t last_count;
    const float *lo; const float *hi;
    const float *offset; const float *scale; const float *means; const float *velocity;
    uint32_t means_len; uint32_t velocity_len; uint32_t crc32;
} nav_policy_data_t;
typedef struct nav_policy {
    uint32_t features; uint32_t count; uint32_t last_count; uint32_t ready; uint32_t rejected;
    ...;
} nav_policy_t;
nav_status_t nav_policy_init(nav_policy_t *self, const nav_policy_data_t *data);
nav_status_t nav_policy_check(const nav_policy_data_t *data);
nav_status_t nav_policy_lookup(nav_policy_t *self, float d, float phi, float h, uint32_t last,
                               float *v_target);
uint32_t nav_policy_data_crc(const nav_policy_data_t *data);
uint32_t nav_crc32_update(uint32_t crc, const uint8_t *data, size_t len);
"""


DBC = ROOT / "protocol" / "blurnav.dbc"
CODEC_ARGS = ["--database-name", "nav_can", "--use-float", "--use-round", "--node", "NAV"]


def can_codec(out_dir: Path | None = None) -> Path:
    """The controller's C pack/unpack code, generated from protocol/blurnav.dbc by cantools
    (`cantools generate_c_source`, CODEC_ARGS) into `out_dir` (default build/can/<DBC hash>/);
    returns the directory holding nav_can.c and nav_can.h."""
    import subprocess  # when it builds: loading the built core needs none of it

    if out_dir is None:
        tag = hashlib.sha256(DBC.read_bytes() + " ".join(CODEC_ARGS).encode()).hexdigest()[:12]
        out_dir = ROOT / "build" / "can" / tag
    out_dir = Path(out_dir)
    if not (out_dir / "nav_can.c").exists() or not (out_dir / "nav_can.h").exists():
        import tempfile

        out_dir.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=out_dir) as tmp:
            cmd = [sys.executable, "-m", "cantools", "generate_c_source", *CODEC_ARGS]
            cmd += ["-o", tmp, str(DBC)]
            subprocess.run(cmd, check=True, capture_output=True, text=True)
            for f in ("nav_can.h", "nav_can.c"):  # header first: a present .c means both are
                os.replace(Path(tmp) / f, out_dir / f)
    return out_dir


def compile_objects(sources, out_dir: Path, defines=(), flags=STRICT, includes=()) -> list[Path]:
    """gcc each source to an object with `flags`; raises CalledProcessError with gcc's output."""
    import subprocess  # when it builds: loading the built core needs none of it

    objs = []
    inc = [f"-I{C_DIR / 'include'}", *(f"-I{d}" for d in includes)]
    for src in sources:
        obj = out_dir / (Path(src).stem + ".o")
        cmd = ["gcc", *flags, *inc, *defines, "-c", str(src), "-o", str(obj)]
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode != 0:
            raise subprocess.CalledProcessError(p.returncode, cmd, p.stdout, p.stderr)
        objs.append(obj)
    return objs


def _load(name: str, lib_path: Path):
    spec = importlib.util.spec_from_file_location(name, lib_path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def _compile_and_load(ffi, name: str, out_dir: Path):
    lib_path = ffi.compile(tmpdir=str(out_dir), verbose=False)
    return _load(name, Path(lib_path))


def _cached(name: str, out_dir: Path, build):
    """Load module `name` from out_dir if built there, else build(tmp_dir) -> FFI in a private
    temporary folder and move the extension in atomically: parallel workers may race."""
    import tempfile

    if name in sys.modules:
        return sys.modules[name]
    out_dir.mkdir(parents=True, exist_ok=True)
    found = sorted(out_dir.glob(f"{name}.*.so"))
    if found:
        return _load(name, found[0])
    with tempfile.TemporaryDirectory(dir=out_dir) as tmp:
        ffi = build(Path(tmp))
        built = Path(ffi.compile(tmpdir=tmp, verbose=False))
        final = out_dir / built.name
        os.replace(built, final)
    return _load(name, final)


UKF_CDEF = (
    STATUS_CDEF
    + """
typedef struct nav_ukf_params {
    REAL alpha, beta, kappa, wheel_noise_rel, wheel_noise_abs, yaw_noise_per_m;
    REAL range_std, bearing_std, wheel_base, gate_chi2;
    uint32_t max_observations, recover_frames;
    REAL recover_std_xy, recover_std_theta;
} nav_ukf_params_t;
typedef struct nav_obs { REAL lx, ly, range, bearing; } nav_obs_t;
typedef struct nav_ukf {
    REAL x[3]; REAL P[9];
    uint32_t ready, last_fused, rejected_nonfinite, rejected_range, cholesky_failures;
    uint32_t rejected_gate, repairs, rejected_numeric, refused_frames, recoveries;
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


UKF_SOURCES = [C_DIR / "src" / f for f in ("nav_ukf.c", "nav_controller.c", "nav_status.c")]
# pip-built extension name -> double scalar?
CORE_MODULES = {"blurnav.runtime_py._nav_core_d": True, "blurnav.runtime_py._nav_core_f": False}


def real_defines(double: bool) -> list[str]:
    return ["-DNAV_REAL_DOUBLE"] if double else []


def core_sources() -> list[Path]:
    """The C the pip-built extension is compiled from: runtime_c/src/*.c and the CAN codec
    (generated from protocol/blurnav.dbc by `can_codec`)."""
    return sorted((C_DIR / "src").glob("*.c")) + [can_codec() / "nav_can.c"]


def core_includes() -> list[Path]:
    return [can_codec()]


def core_source_hash() -> str:
    """Hash of everything the C core extension is built from; compiled into it so a stale build
    is detected at import."""
    h = hashlib.sha256()
    for p in sorted((C_DIR / "src").glob("*.c")) + sorted((C_DIR / "include").glob("*.h")):
        h.update(p.read_bytes())
    h.update(DBC.read_bytes() + " ".join(CODEC_ARGS).encode())
    h.update(Path(__file__).resolve().read_bytes())
    h.update((C_DIR / "strict.flags").read_bytes())
    return h.hexdigest()[:16]


def _ukf_ffi(name: str, double: bool, extra_objects=()) -> "cffi.FFI":
    real = "double" if double else "float"
    import cffi

    ffi = cffi.FFI()
    ffi.cdef(UKF_CDEF.replace("REAL", real))
    ffi.set_source(
        name,
        '#include "nav_ukf.h"\n#include "nav_controller.h"\n',
        include_dirs=[str(C_DIR / "include")],
        define_macros=[("NAV_REAL_DOUBLE", "1")] if double else [],
        extra_objects=[str(o) for o in extra_objects],
    )
    return ffi


def _core_ffi(name: str, double: bool) -> "cffi.FFI":
    real = "double" if double else "float"
    import cffi

    ffi = cffi.FFI()
    cdef = UKF_CDEF + POLICY_CDEF + RUNTIME_CDEF + NODE_CDEF
    ffi.cdef(cdef.replace("REAL", real) + "const char *nav_core_source_hash(void);\n")
    ffi.set_source(
        name,
        '#include "nav_crc32.h"\n#include "nav_policy.h"\n#include "nav_runtime.h"\n'
        '#include "nav_node.h"\n'
        f'static const char *nav_core_source_hash(void) {{ return "{core_source_hash()}"; }}\n',
        include_dirs=[str(C_DIR / "include")],
        define_macros=[("NAV_REAL_DOUBLE", "1")] if double else [],
    )
    return ffi


def core_ffi_double() -> "cffi.FFI":
    """The pip-built double (parity) runtime; setup.py's build_ext adds the strict objects."""
    return _core_ffi("blurnav.runtime_py._nav_core_d", True)


def core_ffi_float() -> "cffi.FFI":
    """The pip-built float (target) runtime."""
    return _core_ffi("blurnav.runtime_py._nav_core_f", False)


def build_ukf_module(out_dir: Path, double: bool):
    """A scratch cffi module of nav_ukf and nav_controller in `out_dir`, built with the double
    (parity) or float (target) scalar (the tests' builds with other flags)."""
    name = f"_nav_ukf_{'double' if double else 'float'}"
    out_dir.mkdir(parents=True, exist_ok=True)
    objs = compile_objects(UKF_SOURCES, out_dir, real_defines(double))
    return _compile_and_load(_ukf_ffi(name, double, objs), name, out_dir)


RUNTIME_CDEF = """
typedef struct nav_runtime_params {
    nav_ukf_params_t ukf;
    nav_controller_params_t controller;
    REAL waypoint_reach;
    uint32_t decision_ticks;
    const nav_policy_data_t *policy;
} nav_runtime_params_t;
typedef struct nav_runtime {
    nav_ukf_t ukf;
    uint32_t n_waypoints, goal_index, ticks;
    REAL h_shift[...];
    REAL d, phi, h, h_feature;
    uint32_t last;
    float v_target;
    uint32_t ready;
    ...;
} nav_runtime_t;
nav_status_t nav_runtime_init(nav_runtime_t *self, const nav_runtime_params_t *params,
                              const REAL (*waypoints)[2], const REAL *rooms,
                              uint32_t n_waypoints, const REAL x0[3], const REAL P0[9]);
nav_status_t nav_runtime_step(nav_runtime_t *self, REAL d_left, REAL d_right,
                              const nav_obs_t *obs, uint32_t n_obs, nav_wheel_cmd_t *cmd);
"""


NODE_CDEF = """
typedef struct nav_can_frame { uint32_t id; uint8_t len; uint8_t data[8]; } nav_can_frame_t;
#define NAV_NODE_MAX_TX ...
#define NAV_CIA402_MAX_TX ...
typedef enum nav_motor_profile { NAV_MOTOR_BLURNAV = 0, NAV_MOTOR_CIA402 = 1 } nav_motor_profile_t;
typedef struct nav_cia402_params {
    uint8_t node_id[2];
    uint8_t controller_id;
    REAL counts_per_m;
    int8_t polarity[2];
    uint32_t drive_timeout_ticks;
    uint32_t enable_timeout_ticks;
} nav_cia402_params_t;
typedef struct nav_cia402_drive {
    uint8_t nmt, hb_lost;
    uint16_t statusword, controlword, emcy_code;
    uint32_t have_status, emcy_pending, hb_age, fresh_position;
    int32_t velocity, position;
    uint32_t waiting_ticks, stuck;
} nav_cia402_drive_t;
typedef struct nav_cia402_counters {
    uint32_t emcy, faults, fault_resets, nmt_starts, heartbeat_lost, wrong_length;
    uint32_t enable_timeouts;
} nav_cia402_counters_t;
typedef struct nav_cia402 {
    nav_cia402_params_t p;
    nav_cia402_drive_t drive[2];
    nav_cia402_counters_t counters;
    uint32_t ready;
} nav_cia402_t;
nav_status_t nav_cia402_init(nav_cia402_t *self, const nav_cia402_params_t *params);
int nav_cia402_owns(const nav_cia402_t *self, uint32_t id);
nav_status_t nav_cia402_rx(nav_cia402_t *self, const nav_can_frame_t *frame);
typedef enum nav_cia402_state {
    NAV_CIA402_UNKNOWN = 0, NAV_CIA402_NOT_READY = 1, NAV_CIA402_SWITCH_ON_DISABLED = 2,
    NAV_CIA402_READY = 3, NAV_CIA402_SWITCHED_ON = 4, NAV_CIA402_OPERATION_ENABLED = 5,
    NAV_CIA402_QUICK_STOP = 6, NAV_CIA402_FAULT_REACTION = 7, NAV_CIA402_FAULT = 8
} nav_cia402_state_t;
nav_cia402_state_t nav_cia402_state_of(uint16_t statusword);
int nav_cia402_enabled(const nav_cia402_t *self, uint32_t wheel);
int nav_cia402_stuck(const nav_cia402_t *self, uint32_t wheel);
int nav_cia402_take_position(nav_cia402_t *self, uint32_t wheel, int32_t *position);
nav_status_t nav_cia402_tick(nav_cia402_t *self, const REAL speed[2], int run,
                             nav_can_frame_t out[5], uint32_t *n_out);
typedef enum nav_node_mode {
    NAV_MODE_WAIT_MISSION = 0, NAV_MODE_RUN = 1, NAV_MODE_FEEDBACK_LOST = 2, NAV_MODE_REFUSED = 3,
    NAV_MODE_DRIVE_FAULT = 4
} nav_node_mode_t;
typedef struct nav_node_params {
    nav_runtime_params_t runtime;
    REAL P0[9];
    uint8_t max_delta_counter;
    uint32_t feedback_timeout_ticks;
    uint32_t feedback_recover_ticks;
    nav_motor_profile_t motor_profile;
    nav_cia402_params_t cia402;
} nav_node_params_t;
typedef struct nav_node_counters {
    uint32_t rx_frames, unknown_id, wrong_length, bad_crc, repeated, wrong_seq, out_of_range;
    uint32_t obs_frames_dropped, feedback_faults, runtime_refused, late_frames, drive_faults;
} nav_node_counters_t;
typedef struct nav_node {
    nav_runtime_t rt;
    nav_node_mode_t mode;
    nav_status_t policy_status;
    uint32_t missing_ticks;
    nav_wheel_cmd_t cmd;
    nav_node_counters_t counters;
    nav_cia402_t cia;
    ...;
} nav_node_t;
nav_status_t nav_node_init(nav_node_t *self, const nav_node_params_t *params);
nav_status_t nav_node_rx(nav_node_t *self, const nav_can_frame_t *frame);
nav_status_t nav_node_tick(nav_node_t *self, nav_can_frame_t out[], uint32_t *n_out);
uint8_t nav_crc8_update(uint8_t crc, const uint8_t *data, size_t len);
nav_status_t nav_e2e_crc(uint16_t data_id, const uint8_t frame[8], uint8_t *crc);
typedef enum nav_e2e_result {
    NAV_E2E_OK = 0, NAV_E2E_WRONG_LENGTH = 1, NAV_E2E_BAD_CRC = 2, NAV_E2E_REPEATED = 3,
    NAV_E2E_WRONG_SEQ = 4
} nav_e2e_result_t;
typedef struct nav_e2e_tx { uint8_t counter; } nav_e2e_tx_t;
typedef struct nav_e2e_rx {
    uint8_t last, synced, max_delta;
    uint32_t ok, wrong_length, bad_crc, repeated, wrong_seq;
} nav_e2e_rx_t;
nav_status_t nav_e2e_tx_init(nav_e2e_tx_t *self);
nav_status_t nav_e2e_protect(nav_e2e_tx_t *self, uint16_t data_id, uint8_t frame[8]);
nav_status_t nav_e2e_rx_init(nav_e2e_rx_t *self, uint8_t max_delta);
nav_status_t nav_e2e_check(nav_e2e_rx_t *self, uint16_t data_id, const uint8_t *frame, size_t len,
                           nav_e2e_result_t *result);
"""
