"""Pose estimate: an unscented Kalman filter on (x, y, theta) built on filterpy.

Motion: the odometry model (Thrun et al. 2005, ch. 5) from left/right wheel travel, with the wheel
noise mapped to the pose through the Jacobian at the mean (additive Q). Observation: each matched
landmark gives z = (range, bearing) in the robot frame; all landmarks of one camera frame are
fused in one stacked update with a per-call R and hx, since their number varies.
Angles are handled explicitly: circular means for theta and bearings, wrapped residuals.
"""

import math

import numpy as np

from blurnav.runtime_py.features import wrap_angle
from blurnav.runtime_py.params import FilterParams

__all__ = ["PoseUKF", "align", "SensorError", "motion_jacobian", "odometry_motion"]


class SensorError(ValueError):
    """A sensor reading the filter cannot use (non-finite, wrong shape)."""


def odometry_motion(x: np.ndarray, d_left: float, d_right: float, wheel_base: float) -> np.ndarray:
    """Pose after wheel travel (d_left, d_right) from pose x, midpoint rule:
    ds = (dl + dr)/2, dtheta = (dr - dl)/b, x' = x + ds cos(theta + dtheta/2), ..."""
    ds = 0.5 * (d_left + d_right)
    dth = (d_right - d_left) / wheel_base
    m = x[2] + 0.5 * dth
    return np.array([x[0] + ds * math.cos(m), x[1] + ds * math.sin(m), wrap_angle(x[2] + dth)])


def motion_jacobian(theta: float, d_left: float, d_right: float, wheel_base: float) -> np.ndarray:
    """d(x', y', theta') / d(dl, dr) of `odometry_motion`, a 3x2 matrix."""
    ds = 0.5 * (d_left + d_right)
    m = theta + 0.5 * (d_right - d_left) / wheel_base
    c, s = math.cos(m), math.sin(m)
    k = ds / (2.0 * wheel_base)
    return np.array(
        [
            [0.5 * c + k * s, 0.5 * c - k * s],
            [0.5 * s - k * c, 0.5 * s + k * c],
            [-1.0 / wheel_base, 1.0 / wheel_base],
        ]
    )


def _mean_x(sigmas: np.ndarray, Wm: np.ndarray) -> np.ndarray:
    x = Wm @ sigmas
    x[2] = math.atan2(Wm @ np.sin(sigmas[:, 2]), Wm @ np.cos(sigmas[:, 2]))
    return x


def _residual_x(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    y = a - b
    y[2] = wrap_angle(y[2])
    return y


def _add_x(x: np.ndarray, dx: np.ndarray) -> np.ndarray:
    y = x + dx
    y[2] = wrap_angle(y[2])
    return y


def _mean_z(sigmas: np.ndarray, Wm: np.ndarray) -> np.ndarray:
    z = Wm @ sigmas
    z[1::2] = np.arctan2(Wm @ np.sin(sigmas[:, 1::2]), Wm @ np.cos(sigmas[:, 1::2]))
    return z


def _residual_z(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    y = a - b
    y[1::2] = (y[1::2] + math.pi) % (2.0 * math.pi) - math.pi
    return y


def _hx(x: np.ndarray, landmarks: np.ndarray) -> np.ndarray:
    """Predicted (range, bearing) of each landmark from pose x, stacked [r1, b1, r2, b2, ...]."""
    dx = landmarks[:, 0] - x[0]
    dy = landmarks[:, 1] - x[1]
    z = np.empty(2 * len(landmarks))
    z[0::2] = np.hypot(dx, dy)
    z[1::2] = (np.arctan2(dy, dx) - x[2] + math.pi) % (2.0 * math.pi) - math.pi
    return z


def _no_hx(x: np.ndarray) -> np.ndarray:
    raise RuntimeError("PoseUKF passes hx to every update")


def align(rows: np.ndarray) -> tuple[float, float, float] | None:
    """The pose (x, y, theta) that maps the landmarks' measured positions in the robot frame,
    (range cos bearing, range sin bearing), onto their map positions best in least squares (2D
    Procrustes: theta from the centred cross and dot sums, then the translation). None for
    fewer than two landmarks or a degenerate frame. Plain loops, in the C runtime's order."""
    n = len(rows)
    if n < 2:
        return None
    px = [r * math.cos(b) for r, b in zip(rows[:, 2], rows[:, 3], strict=True)]
    py = [r * math.sin(b) for r, b in zip(rows[:, 2], rows[:, 3], strict=True)]
    mx, my = rows[:, 0].tolist(), rows[:, 1].tolist()
    cpx = cpy = cmx = cmy = 0.0
    for i in range(n):
        cpx += px[i]
        cpy += py[i]
        cmx += mx[i]
        cmy += my[i]
    cpx, cpy, cmx, cmy = cpx / n, cpy / n, cmx / n, cmy / n
    dot = cross = 0.0
    for i in range(n):
        ax, ay, bx, by = px[i] - cpx, py[i] - cpy, mx[i] - cmx, my[i] - cmy
        dot += ax * bx + ay * by
        cross += ax * by - ay * bx
    if not dot * dot + cross * cross > 1e-12:
        return None
    th = math.atan2(cross, dot)
    c, s = math.cos(th), math.sin(th)
    return cmx - (c * cpx - s * cpy), cmy - (s * cpx + c * cpy), wrap_angle(th)


class PoseUKF:
    """UKF on the pose (x, y, theta), world frame, m and rad.

    `predict(d_left, d_right)` once per tick, then `update(rows)` with the frame's detections.
    """

    def __init__(self, params: FilterParams, wheel_base: float, x0, P0):
        self.params = params
        self.wheel_base = wheel_base
        # filterpy (and the plotting it imports) loads with the first Python filter, not with
        # every command that imports this module
        from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

        points = MerweScaledSigmaPoints(
            3, alpha=params.alpha, beta=params.beta, kappa=params.kappa, subtract=_residual_x
        )
        self.kf = UnscentedKalmanFilter(
            dim_x=3,
            dim_z=2,
            dt=1.0,  # the odometry model has no time in it
            hx=_no_hx,
            fx=self._fx,
            points=points,
            x_mean_fn=_mean_x,
            z_mean_fn=_mean_z,
            residual_x=_residual_x,
            residual_z=_residual_z,
            state_add=_add_x,
        )
        self.kf.x = np.array(x0, dtype=float)
        self.kf.P = np.array(P0, dtype=float)
        self.last_fused = 0
        self.rejected_gate = 0
        """Landmarks refused by the Mahalanobis gate (fault counter)."""
        self.refused_frames = 0
        """Camera frames in a row, up to now, in which the gate refused every landmark."""
        self.recoveries = 0
        """Re-localizations after recover_frames such frames (fault counter)."""

    @property
    def x(self) -> np.ndarray:
        return self.kf.x

    @property
    def P(self) -> np.ndarray:
        return self.kf.P

    def _fx(self, x: np.ndarray, dt: float, d_left: float, d_right: float) -> np.ndarray:
        return odometry_motion(x, d_left, d_right, self.wheel_base)

    def process_noise(self, d_left: float, d_right: float) -> np.ndarray:
        """Q = J diag(var_l, var_r) J^T + yaw random walk; var_w = (rel |d_w|)^2 + abs^2."""
        p = self.params
        var = np.array(
            [(p.wheel_noise_rel * d) ** 2 + p.wheel_noise_abs**2 for d in (d_left, d_right)]
        )
        J = motion_jacobian(self.kf.x[2], d_left, d_right, self.wheel_base)
        Q = (J * var) @ J.T
        Q[2, 2] += p.yaw_noise_per_m**2 * abs(0.5 * (d_left + d_right))
        return Q

    def predict(self, d_left: float, d_right: float) -> None:
        """Propagate with one tick of wheel travel (m, left and right)."""
        if not (math.isfinite(d_left) and math.isfinite(d_right)):
            raise SensorError(f"odometry is not finite: ({d_left!r}, {d_right!r})")
        self.kf.Q = self.process_noise(d_left, d_right)
        self.kf.predict(d_left=d_left, d_right=d_right)
        self.kf.P = 0.5 * (self.kf.P + self.kf.P.T)

    def gate(self, rows: np.ndarray) -> np.ndarray:
        """Which landmarks pass the gate: y_j^T S_j^-1 y_j <= gate_chi2, with y_j the innovation
        of landmark j and S_j its own 2x2 innovation covariance (from the prior sigma points,
        plus R). Each landmark is judged alone, so one outlier cannot hide behind the others."""
        p = self.params
        sig_h = np.array([_hx(s, rows[:, :2]) for s in self.kf.sigmas_f])
        zp = _mean_z(sig_h, self.kf.Wm)
        dz = np.array([_residual_z(h, zp) for h in sig_h])
        z = np.empty(2 * len(rows))
        z[0::2], z[1::2] = rows[:, 2], rows[:, 3]
        y = _residual_z(z, zp)
        keep = np.empty(len(rows), dtype=bool)
        for j in range(len(rows)):
            d = dz[:, 2 * j : 2 * j + 2]
            S = (d.T * self.kf.Wc) @ d + np.diag([p.range_std**2, p.bearing_std**2])
            yj = y[2 * j : 2 * j + 2]
            det = S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]
            d2 = (S[1, 1] * yj[0] ** 2 - 2.0 * S[0, 1] * yj[0] * yj[1] + S[0, 0] * yj[1] ** 2) / det
            keep[j] = d2 <= p.gate_chi2
        return keep

    def update(self, rows: np.ndarray) -> int:
        """Fuse one camera frame: rows of (map x, map y, range, bearing). Returns how many fused.

        At most `max_observations` landmarks, the nearest by measured range first; then, if
        gate_chi2 > 0, those failing the Mahalanobis gate are dropped and counted.
        """
        rows = np.asarray(rows, dtype=float)
        if rows.ndim != 2 or (len(rows) and rows.shape[1] != 4):
            raise SensorError(f"observation rows must be (N, 4), got shape {rows.shape}")
        if not np.all(np.isfinite(rows)):
            raise SensorError("observation holds a non-finite value")
        if len(rows) == 0:
            self.last_fused = 0
            return 0
        rows = rows[np.argsort(rows[:, 2], kind="stable")[: self.params.max_observations]]
        if self.params.gate_chi2 > 0.0:
            seen = rows
            keep = self.gate(rows)
            self.rejected_gate += int(np.sum(~keep))
            rows = rows[keep]
            if len(rows) == 0:
                self.last_fused = 0
                self._refused_frame(seen)
                return 0
            self.refused_frames = 0
        n = len(rows)
        z = np.empty(2 * n)
        z[0::2], z[1::2] = rows[:, 2], rows[:, 3]
        R = np.diag(np.tile([self.params.range_std**2, self.params.bearing_std**2], n))
        self.kf.update(z, R=R, hx=_hx, landmarks=rows[:, :2])
        self.kf.P = 0.5 * (self.kf.P + self.kf.P.T)
        self.last_fused = n
        return n

    def _refused_frame(self, rows: np.ndarray) -> None:
        """A frame whose every landmark the gate refused. After recover_frames of them in a row
        the estimate is taken to be wrong, not the landmarks, and the filter re-localizes from
        this frame alone (`align`): x becomes the pose that best maps the measured landmarks
        onto their map positions, P = diag(recover_std_xy^2, recover_std_xy^2,
        recover_std_theta^2). Widening P would not do: with landmarks 0.2 to 0.5 m away and an
        estimate a metre off, the measurement model is far from linear over the spread, and the
        filter does not converge. Without either, a filter that has drifted far while it was
        confident refuses, forever, every landmark that would correct it."""
        p = self.params
        self.refused_frames += 1
        if p.recover_frames == 0 or self.refused_frames < p.recover_frames:
            return
        pose = align(rows)
        if pose is None:
            return  # one landmark, or all at one point: try again on the next frame
        self.kf.x = np.array(pose)
        vxy, vth = p.recover_std_xy * p.recover_std_xy, p.recover_std_theta * p.recover_std_theta
        self.kf.P = np.diag([vxy, vxy, vth])
        self.refused_frames = 0
        self.recoveries += 1
