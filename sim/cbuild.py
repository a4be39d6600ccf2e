"""cffi (API mode) build of the world's per-tick C (sim/csrc/world_tick.c): pip builds it with
blurnav (`setup.py` -> `world_ffi`) into `blurnav.sim._world_tick`, our C compiled with the strict
flags of runtime_c/strict.flags, cffi's wrapper with the compiler's defaults. The module carries
the hash of its sources, so sim/world.py refuses a stale build.

This file is also executed on its own by cffi's setuptools hook, so it imports nothing of
blurnav.
"""

import hashlib
from pathlib import Path

import cffi

ROOT = Path(__file__).resolve().parent.parent
CSRC = ROOT / "sim" / "csrc"
MODULE = "blurnav.sim._world_tick"
SOURCES = [CSRC / "world_tick.c"]
__all__ = ["CDEF", "CSRC", "MODULE", "SOURCES", "source_hash", "world_ffi"]

CDEF = """
typedef struct sim_vect { double x, y; } sim_vect_t;
typedef struct sim_shape_filter { uintptr_t group; unsigned int categories, mask; }
    sim_shape_filter_t;
typedef struct sim_point_query_info {
    const void *shape; sim_vect_t point; double distance; sim_vect_t gradient;
} sim_point_query_info_t;
typedef struct sim_chipmunk {
    double (*body_get_angle)(const void *body);
    double (*body_get_angular_velocity)(const void *body);
    sim_vect_t (*body_get_position)(const void *body);
    sim_vect_t (*body_get_velocity)(const void *body);
    void (*body_set_velocity)(void *body, sim_vect_t v);
    void (*body_set_angular_velocity)(void *body, double w);
    void (*space_step)(void *space, double dt);
    const void *(*space_point_query_nearest)(void *space, sim_vect_t point, double max_distance,
                                             sim_shape_filter_t filter,
                                             sim_point_query_info_t *out);
} sim_chipmunk_t;
typedef struct sim_world {
    sim_chipmunk_t cp;
    void *space, *body;
    sim_shape_filter_t wall_filter;
    const double *positions;
    const int64_t *sorted, *start;
    int64_t grid_rows, grid_cols;
    double ox, oy, cell;
    double view_half, camera_offset, camera_depth, camera_width;
    double half_length, half_width, stop_distance, reach;
    double dt, max_accel, max_rot_accel, wheel_base, scale_l, scale_r;
    int32_t substeps;
    double wheel_l, wheel_r, travel_l, travel_r, distance;
    double x, y, th, v, w;
    uint32_t capacity;
    double *view_x, *view_y, *fx, *fy, *u, *noise, *bearing, *rows;
} sim_world_t;
void sim_pose(sim_world_t *w);
int sim_forward_blocked(sim_world_t *w);
int32_t sim_view(sim_world_t *w);
uint32_t sim_detect(sim_world_t *w, uint32_t n, double p_detect, double range_std,
                    double bearing_std, int sort);
void sim_substeps(sim_world_t *w, double cmd_l, double cmd_r, double rel_l, double rel_r,
                  double add_l, double add_r);
const char *sim_world_tick_source_hash(void);
"""


def source_hash() -> str:
    """Hash of what the module is built from: the C, its header, this file and the flags."""
    h = hashlib.sha256()
    for p in [*SOURCES, CSRC / "world_tick.h", Path(__file__).resolve()]:
        h.update(p.read_bytes())
    h.update((ROOT / "runtime_c" / "strict.flags").read_bytes())
    return h.hexdigest()[:16]


def world_ffi() -> cffi.FFI:
    """The pip-built module; setup.py's build_ext adds the objects of SOURCES."""
    ffi = cffi.FFI()
    ffi.cdef(CDEF)
    ffi.set_source(
        MODULE,
        '#include "world_tick.h"\n'
        f'static const char *sim_world_tick_source_hash(void) {{ return "{source_hash()}"; }}\n',
        include_dirs=[str(CSRC)],
    )
    return ffi
