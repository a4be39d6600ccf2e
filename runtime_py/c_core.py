"""The C core (runtime_c) behind the pure-Python runtime's interfaces: `CPoseUKF` is a drop-in
for `PoseUKF`, `c_steer` for `steer`. Selected with `Navigator(..., runtime="c")`, i.e.
`blurnav eval --runtime c` / `blurnav train --runtime c`.

`CPolicyData` binds a cluster policy to the C lookup at run time (a nav_policy_data_t over its
float32 arrays), `CClusterPolicy` looks up through it: any number of policies in one process,
nothing compiled at run time.

The C runtime is the extension pip builds with blurnav (`setup.py`; `make venv` runs the install):
`runtime_py._nav_core_d` (double scalar, the default: the parity build, whose results match the
Python runtime to 1e-9) and `runtime_py._nav_core_f` (float, as on the target). An extension
built from other C sources than runtime_c/ holds now is refused with the command that rebuilds it.
"""

import importlib
import math
from functools import cache

import numpy as np

from blurnav.runtime_py.cbuild import CORE_MODULES, core_source_hash
from blurnav.runtime_py.controller import WheelCommand
from blurnav.runtime_py.features import Features
from blurnav.runtime_py.params import ControllerParams, FilterParams, RobotGeometry
from blurnav.runtime_py.policies.clusters import POLICY_DATA_VERSION, ClusterPolicy, policy_crc32
from blurnav.runtime_py.ukf import SensorError

__all__ = [
    "CCoreError",
    "CClusterPolicy",
    "CPolicyData",
    "CPoseUKF",
    "CSteer",
    "c_module",
    "c_steer",
    "check_c_state",
    "controller_params",
    "runtime_params",
    "ukf_params",
]


class CCoreError(RuntimeError):
    """The C core extension is missing or was built from other sources."""


@cache
def c_module(double: bool = True):
    """The pip-built cffi module of the C core, checked against the sources in runtime_c/."""
    name = next(n for n, d in CORE_MODULES.items() if d == double)
    rebuild = "rebuild it with `make venv` (pip install --no-build-isolation -e .)"
    try:
        mod = importlib.import_module(name)
    except ImportError as e:
        raise CCoreError(f"the C core extension {name} is not built ({e}); {rebuild}") from None
    built = mod.ffi.string(mod.lib.nav_core_source_hash()).decode()
    if built != core_source_hash():
        raise CCoreError(
            f"the C core extension {name} was built from other sources than runtime_c/ holds now "
            f"(built {built}, sources {core_source_hash()}); {rebuild}"
        )
    return mod


def ukf_params(mod, params: FilterParams, wheel_base: float):
    """A nav_ukf_params_t of the cffi module `mod` from the [filter] config and the wheel base."""
    return mod.ffi.new(
        "nav_ukf_params_t *",
        dict(
            alpha=params.alpha,
            beta=params.beta,
            kappa=params.kappa,
            wheel_noise_rel=params.wheel_noise_rel,
            wheel_noise_abs=params.wheel_noise_abs,
            yaw_noise_per_m=params.yaw_noise_per_m,
            range_std=params.range_std,
            bearing_std=params.bearing_std,
            wheel_base=wheel_base,
            gate_chi2=params.gate_chi2,
            max_observations=params.max_observations,
            recover_frames=params.recover_frames,
            recover_std_xy=params.recover_std_xy,
            recover_std_theta=params.recover_std_theta,
        ),
    )


def controller_params(mod, ctl: ControllerParams, geo: RobotGeometry):
    """A nav_controller_params_t of the cffi module `mod` from the config."""
    return mod.ffi.new(
        "nav_controller_params_t *",
        dict(
            k_heading=ctl.k_heading,
            max_turn_rate=ctl.max_turn_rate,
            hold_radius=ctl.hold_radius,
            wheel_base=geo.wheel_base,
            camera_offset=geo.camera_offset,
            max_wheel_speed=geo.max_wheel_speed,
            lookahead=ctl.lookahead,
        ),
    )


class CPolicyData:
    """A nav_policy_data_t of the cffi module `mod` over a ClusterPolicy's float32 arrays, its
    CRC-32 computed here (zlib, as the header generator does), so nav_policy_init checks that the
    arrays reached C intact. `.data` is the descriptor; this object keeps the arrays alive: keep
    it as long as anything bound to them."""

    def __init__(self, mod, policy: ClusterPolicy):
        ffi = mod.ffi
        self.policy = policy
        arrays = (policy.lo, policy.hi, policy.offset, policy.scale, policy.means)
        self._arrays = [
            ffi.new("float[]", [float(x) for x in np.ravel(a)])
            for a in (*arrays, policy.velocities)
        ]
        k = len(policy.velocities)
        last = k if policy.last_count is None else policy.last_count
        crc = policy_crc32(POLICY_DATA_VERSION, policy.features, last, *arrays, policy.velocities)
        self.data = ffi.new(
            "nav_policy_data_t *",
            dict(
                version=POLICY_DATA_VERSION,
                features=policy.features,
                count=k,
                last_count=last,
                lo=self._arrays[0],
                hi=self._arrays[1],
                offset=self._arrays[2],
                scale=self._arrays[3],
                means=self._arrays[4],
                velocity=self._arrays[5],
                means_len=3 * k,
                velocity_len=k,
                crc32=crc,
            ),
        )


def _status_name(mod, status) -> str:
    return mod.ffi.string(mod.lib.nav_status_name(status)).decode()


class CClusterPolicy:
    """A ClusterPolicy's lookup in C (nav_policy_lookup on the float runtime, as on the
    target), bound at run time; a Policy (Features -> m/s) like the Python one, and as exact
    (tests/test_c_policy.py)."""

    def __init__(self, policy: ClusterPolicy):
        self._m = c_module(False)
        self._data = CPolicyData(self._m, policy)
        self._p = self._m.ffi.new("nav_policy_t *")
        self._v = self._m.ffi.new("float *")
        status = self._m.lib.nav_policy_init(self._p, self._data.data)
        if status != self._m.lib.NAV_OK:
            raise ValueError(f"nav_policy_init: {_status_name(self._m, status)}")
        self.spec = policy.spec
        self.room = policy.room
        self.goal_distance = policy.goal_distance

    @property
    def rejected(self) -> int:
        return int(self._p.rejected)

    def __call__(self, f: Features) -> float:
        status = self._m.lib.nav_policy_lookup(self._p, f.d, f.phi, f.h, int(f.last), self._v)
        if status != self._m.lib.NAV_OK:
            raise ValueError(
                f"nav_policy_lookup{(f.d, f.phi, f.h, f.last)}: {_status_name(self._m, status)}"
            )
        return float(self._v[0])


def check_c_state(cfg) -> None:
    """Refuse, with one ValueError line, a config whose features the C runtime does not compute:
    nav_runtime.c measures d to the current waypoint (eq. 7, learning.goal_distance "waypoint");
    h against the room (learning.room) and the last-leg flag it computes as the policy data say."""
    learning = getattr(cfg, "learning", None)
    goal = getattr(learning, "goal_distance", "waypoint")
    if goal != "waypoint":
        raise ValueError(
            f"learning.goal_distance = {goal!r}: the C runtime (nav_runtime.c) computes d to the "
            "current waypoint only (eq. 7, 'waypoint')"
        )


def runtime_params(mod, cfg, policy: CPolicyData | None = None):
    """A nav_runtime_params_t of the cffi module `mod` from a config with the sections filter,
    controller and robot (blurnav.trainer.config.Config), bound to `policy` (keep that alive as
    long as the params and what is initialized from them) or to no policy (NULL). A config whose
    features are not the ones nav_runtime.c computes (check_c_state) is refused."""
    check_c_state(cfg)
    p = mod.ffi.new("nav_runtime_params_t *")
    if policy is not None:
        p.policy = policy.data
    p.ukf = ukf_params(mod, cfg.filter, cfg.robot.wheel_base)[0]
    p.controller = controller_params(mod, cfg.controller, cfg.geometry)[0]
    p.waypoint_reach = cfg.controller.waypoint_reach
    p.decision_ticks = cfg.decision_ticks
    return p


class CPoseUKF:
    """PoseUKF's interface on the C filter (nav_ukf.c)."""

    def __init__(self, params: FilterParams, wheel_base: float, x0, P0, double: bool = True):
        self._m = c_module(double)
        ffi, lib = self._m.ffi, self._m.lib
        self._real = np.float64 if double else np.float32  # nav_obs_t's scalar
        self.params = params
        p = ukf_params(self._m, params, wheel_base)
        self._u = ffi.new("nav_ukf_t *")
        self._no_obs = ffi.new("nav_obs_t[]", 1)  # what a frame without detections passes
        self._ok, self._predict, self._update = lib.NAV_OK, lib.nav_ukf_predict, lib.nav_ukf_update
        status = lib.nav_ukf_init(self._u, p, list(map(float, x0)), list(np.ravel(P0)))
        if status != lib.NAV_OK:
            raise ValueError(f"nav_ukf_init: {ffi.string(lib.nav_status_name(status)).decode()}")

    @property
    def x(self) -> np.ndarray:
        return np.array(list(self._u.x))

    @property
    def P(self) -> np.ndarray:
        return np.array(list(self._u.P)).reshape(3, 3)

    @property
    def last_fused(self) -> int:
        return int(self._u.last_fused)

    @property
    def rejected_gate(self) -> int:
        return int(self._u.rejected_gate)

    @property
    def refused_frames(self) -> int:
        return int(self._u.refused_frames)

    @property
    def recoveries(self) -> int:
        return int(self._u.recoveries)

    def _check(self, status, what):
        lib = self._m.lib
        if status != lib.NAV_OK:
            name = self._m.ffi.string(lib.nav_status_name(status)).decode()
            raise SensorError(f"{what} refused by the C filter: {name}")

    def predict(self, d_left: float, d_right: float) -> None:
        status = self._predict(self._u, d_left, d_right)
        if status != self._ok:
            self._check(status, "odometry")

    def update(self, rows: np.ndarray) -> int:
        rows = np.asarray(rows, dtype=float)
        if rows.ndim != 2 or (len(rows) and rows.shape[1] != 4):
            raise SensorError(f"observation rows must be (N, 4), got shape {rows.shape}")
        n = len(rows)
        if n:  # nav_obs_t is four REALs: the rows as they are, in the build's scalar
            packed = np.ascontiguousarray(rows, dtype=self._real)
            obs = self._m.ffi.from_buffer("nav_obs_t[]", packed)
        else:
            obs = self._no_obs
        status = self._update(self._u, obs, n)
        if status != self._ok:
            self._check(status, "observation")
        return self.last_fused


class CSteer:
    """steer() on the C controller (nav_controller.c) for one (ctl, geo): its parameter and
    output structs made once, so a tick pays for the call alone."""

    def __init__(self, ctl: ControllerParams, geo: RobotGeometry):
        m = self._m = c_module(True)
        self._p = controller_params(m, ctl, geo)
        self._out = m.ffi.new("nav_wheel_cmd_t *")
        self._nav_steer, self._ok = m.lib.nav_steer, m.lib.NAV_OK

    def __call__(self, phi: float, d: float, v_target: float, final_goal: bool) -> WheelCommand:
        out = self._out
        status = self._nav_steer(self._p, phi, d, v_target, int(final_goal), out)
        if status != self._ok:
            if not (math.isfinite(phi) and math.isfinite(d) and math.isfinite(v_target)):
                raise ValueError(f"controller inputs must be finite: phi={phi!r} d={d!r}")
            name = self._m.ffi.string(self._m.lib.nav_status_name(status)).decode()
            raise ValueError(f"nav_steer: {name}")
        return WheelCommand(v=out.v, omega=out.omega, v_left=out.v_left, v_right=out.v_right)


@cache
def _c_steer(ctl: ControllerParams, geo: RobotGeometry) -> CSteer:
    return CSteer(ctl, geo)


def c_steer(
    phi: float,
    d: float,
    v_target: float,
    final_goal: bool,
    ctl: ControllerParams,
    geo: RobotGeometry,
) -> WheelCommand:
    """steer() on the C controller (nav_controller.c); a Navigator binds a CSteer instead."""
    return _c_steer(ctl, geo)(phi, d, v_target, final_goal)
