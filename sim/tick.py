"""The world's per-tick C (sim/csrc/world_tick.c) bound to one World's pymunk space.

`WorldTick` owns a sim_world_t: the chipmunk entry points taken from pymunk's own cffi module,
the space and body pymunk built, the landmark grid's arrays, the camera's buffers and the
episode's state (time, wheel speeds, odometry, the obstacle stop's). The C repeats the reference
Python (sim/reference.py) operation for operation: the step (the command's clamp, the obstacle
stop, the substeps), the probe and the camera footprint. What it does not take over stays in
sim/world.py: every random draw (numpy's generators, in the same order), the arctan2 of the
bearings (numpy's, which is not libm's on every CPU) and the blur model.
"""

import importlib
from functools import cache

import numpy as np
import pymunk
from pymunk._chipmunk import ffi as _cp_ffi
from pymunk._chipmunk import lib as _cp_lib

from blurnav.sim.cbuild import CSRC, MODULE, source_hash

__all__ = ["WorldTick", "WorldTickError", "tick_module"]

# sim_chipmunk_t's fields and the chipmunk functions they point to
_ENTRY_POINTS = {
    "body_get_angle": "cpBodyGetAngle",
    "body_get_angular_velocity": "cpBodyGetAngularVelocity",
    "body_get_position": "cpBodyGetPosition",
    "body_get_velocity": "cpBodyGetVelocity",
    "body_set_velocity": "cpBodySetVelocity",
    "body_set_angular_velocity": "cpBodySetAngularVelocity",
    "space_step": "cpSpaceStep",
    "space_point_query_nearest": "cpSpacePointQueryNearest",
}
# our copies of chipmunk's structs and the originals, with the fields that must coincide
_STRUCTS = {
    "sim_vect_t": ("cpVect", ("x", "y")),
    "sim_shape_filter_t": ("cpShapeFilter", ("group", "categories", "mask")),
    "sim_point_query_info_t": ("cpPointQueryInfo", ("shape", "point", "distance", "gradient")),
}


class WorldTickError(RuntimeError):
    """The world's C extension is missing, stale, or does not fit the installed pymunk."""


@cache
def tick_module():
    """The pip-built module, checked against sim/csrc and against pymunk's chipmunk layout;
    returns (module, a sim_chipmunk_t filled with chipmunk's entry points)."""
    rebuild = "rebuild it with `make venv` (pip install --no-build-isolation -e .)"
    try:
        mod = importlib.import_module(MODULE)
    except ImportError as e:
        raise WorldTickError(
            f"the world's C extension {MODULE} is not built ({e}); {rebuild}"
        ) from None
    built = mod.ffi.string(mod.lib.sim_world_tick_source_hash()).decode()
    # from a checkout the sources are at hand and a stale build is refused; an installed wheel
    # carries the module alone
    if CSRC.is_dir() and built != source_hash():
        raise WorldTickError(
            f"the world's C extension {MODULE} was built from other sources than sim/csrc holds "
            f"now (built {built}, sources {source_hash()}); {rebuild}"
        )
    ffi = mod.ffi
    for ours, (theirs, fields) in _STRUCTS.items():
        same = ffi.sizeof(ours) == _cp_ffi.sizeof(theirs) and all(
            ffi.offsetof(ours, f) == _cp_ffi.offsetof(theirs, f) for f in fields
        )
        if not same:
            raise WorldTickError(
                f"pymunk {pymunk.version}'s {theirs} is not laid out as sim/csrc's {ours}"
            )
    table = ffi.new("sim_chipmunk_t *")
    types = dict(ffi.typeof("sim_chipmunk_t").fields)
    for field, name in _ENTRY_POINTS.items():
        theirs = _cp_ffi.typeof(getattr(_cp_lib, name))
        if len(theirs.args) != len(types[field].type.args):
            raise WorldTickError(f"pymunk {pymunk.version}'s {name} takes other arguments")
        address = int(_cp_ffi.cast("uintptr_t", _cp_ffi.addressof(_cp_lib, name)))
        setattr(table, field, ffi.cast(types[field].type, address))
    return mod, table


def _pointer(ffi, cdata) -> object:
    """A pymunk (chipmunk) pointer as a void * of our module."""
    return ffi.cast("void *", int(_cp_ffi.cast("uintptr_t", cdata)))


class WorldTick:
    """The sim_world_t of one World (sim/world.py): read and written by its methods only."""

    def __init__(self, world):
        mod, table = tick_module()
        ffi = mod.ffi
        self.ffi, self.lib = ffi, mod.lib
        p, r, lms = world.p, world.robot, world.landmarks
        c = ffi.new("sim_world_t *")
        c.cp = table[0]
        try:
            c.space = _pointer(ffi, world.space._space)
            c.body = _pointer(ffi, world.body._body)
        except AttributeError as e:  # pymunk's own handles, stable within the pinned version
            raise WorldTickError(f"pymunk {pymunk.version} keeps no chipmunk handle: {e}") from None
        f = world._wall_filter
        c.wall_filter = {"group": f.group, "categories": f.categories, "mask": f.mask}
        # the landmark grid, C-contiguous (LandmarkMap's own arrays, kept alive here)
        self._grid = (
            np.ascontiguousarray(lms.positions, dtype=np.float64),
            np.ascontiguousarray(lms._sorted, dtype=np.int64),
            np.ascontiguousarray(lms._start, dtype=np.int64),
        )
        c.positions = ffi.cast("double *", self._grid[0].ctypes.data)
        c.sorted = ffi.cast("int64_t *", self._grid[1].ctypes.data)
        c.start = ffi.cast("int64_t *", self._grid[2].ctypes.data)
        c.grid_rows, c.grid_cols = int(lms.shape[0]), int(lms.shape[1])
        c.ox, c.oy, c.cell = lms._ox, lms._oy, lms.cell
        c.view_half = world._view_half
        c.camera_offset, c.camera_depth, c.camera_width = (
            r.camera_offset,
            r.camera_depth,
            r.camera_width,
        )
        c.half_length, c.half_width = r.length / 2, r.width / 2
        c.stop_distance, c.reach = p.stop_distance, world._reach
        c.dt, c.substeps = p.dt, p.substeps
        c.max_accel, c.max_rot_accel, c.wheel_base = r.max_accel, r.max_rot_accel, r.wheel_base
        c.scale_l, c.scale_r = world.wheel_scale
        c.max_wheel_speed, c.stop_hold_s = r.max_wheel_speed, p.stop_hold_s
        c.stop_refire_s, c.stop_backoff_speed = p.stop_refire_s, p.stop_backoff_speed
        # the state of a new episode (ffi.new zeroes the rest: wheel speeds, travel, stops)
        c.t = c.hold_left = c.pushed_s = c.distance = 0.0
        # the camera's buffers: room for every landmark one footprint query can return
        cap = max(1, lms.max_in_box(world._view_half))
        self.capacity = c.capacity = cap
        self.view = np.zeros((4, cap))  # map x, map y, robot-frame x, y
        self.u = np.zeros(cap)
        self.noise = np.zeros((cap, 2))
        self.bearing = np.zeros(cap)
        self.rows = np.zeros((cap, 4))
        buffers = {"view_x": self.view[0], "view_y": self.view[1], "fx": self.view[2],
                   "fy": self.view[3], "u": self.u, "noise": self.noise,
                   "bearing": self.bearing, "rows": self.rows}  # fmt: skip
        for name, arr in buffers.items():
            setattr(c, name, ffi.cast("double *", arr.ctypes.data))
        self.c = c
        self._views: list[tuple | None] = [None] * (cap + 1)

    def views(self, n: int) -> tuple:
        """The first n entries of the buffers a camera frame draws into and reads: u, noise,
        robot-frame y and x, bearing (views made once per n, not every frame)."""
        v = self._views[n]
        if v is None:
            v = self._views[n] = (
                self.u[:n],
                self.noise[:n],
                self.view[3, :n],
                self.view[2, :n],
                self.bearing[:n],
            )
        return v
