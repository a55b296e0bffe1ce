"""The off-board testbed's complementary quaternion filter, with QUEST, a bias integrator and a
multirotor-aware accelerometer channel.

quaternion-offboard-controller.txt §V, eqs. (17)–(25): the gyro is integrated with the
norm-preserving step ``q̂(t+T) = q̂(t) ⊗ exp(½ ∫ω dt)`` (here ``quat_exp(ω T)`` of the rotation
vector); QUEST turns accelerometer + magnetometer into ``q_QUEST``; the error
``q̃ = q_QUEST ⊗ q̂*`` (flipped so ``q̃0 ≥ 0``) is a rotation in world axes, and the correction
``q̂̇ = ½ q̂ ⊗ ω_b + K_e [0, q̃1, q̃2, q̃3] ⊗ q̂`` equals a body rate ``ω̃_b = R̂ᵀ (2 K_e q̃_vec)``.

Here the world error vector ``e_w = 2 q̃_vec`` (≈ α r_e) is split: its horizontal part is the
tilt error (gain ``k_tilt``, from the accelerometer) and its vertical part the heading error
(gain ``k_heading``, from the magnetometer). The magnetometer enters QUEST heading-only, so a
magnetic disturbance moves the heading and never the tilt. An integral term learns the gyro
bias (Mahony et al. 2008): ``b̂̇ = −R̂ᵀ (k_i,tilt e_tilt + k_i,heading e_heading + …)``.

Multirotor accelerometer (``accel_model="multirotor"``): thrust is along body z, so in a
manoeuvre the accelerometer's x/y read rotor drag ``−(k_d/m) v_b`` and ``f`` is not ``−g``:
the tilt channel is weighted down when ``|‖f‖ − g| > 0`` and gated when the measured gravity
direction disagrees with the estimate by more than ``accel_gate_deg`` (re-opened after
``reopen_s`` of continuous rejection in unaccelerated flight, so a 90° error still converges).
With GPS the tilt is also corrected by velocity matching, delay-aligned on the GPS
measurement time: over a baseline ``[t1, t2]`` the velocity change predicted from the
accelerometer, ``F + g Δt`` with ``F = ∫ R̂ f dt``, differs from GPS by ``e = δθ × F`` for a
world attitude error δθ, so ``δθ⊥ = F × e / |F|²``. ``accel_model="naive"`` assumes ``f ≈ −g``
always (the textbook filter; it tilts by degrees when the vehicle accelerates).

A velocity match more than ``realign_deg`` off means the filter has lost its attitude — started
in flight at identity with the vehicle tilted π/4, where the accelerometer reads thrust and
agrees with any estimate: the estimate is re-aligned at once on the match and the field
(``VelocityMatcher.realigned``, TRIAD), and velocity matching starts a fresh window (the old one
integrated the wrong attitude), instead of steering there at ``k_gps`` (2 s a radian). The next
match checks it: more than ``confirm_deg`` off (the first window's estimate was still being
steered by the magnetometer, so its E was not constant), it re-aligns again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.estimate import Estimate, EstimatorHealth
from companion.estimators.base import DEFAULT_MAG_NED, GRAVITY, finite
from companion.estimators.quest import accel_mag_quat
from companion.estimators.velmatch import VelocityMatcher
from mavhil.geometry import IDENTITY, quat_exp, quat_mul, quat_rotate_inv
from mavhil.measurements import GpsSample, SensorFrame

__all__ = ["ComplementaryConfig", "ComplementaryFilter", "for_airframe"]

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class ComplementaryConfig:
    k_tilt: float = 1.0  # rad/s per rad: K_e of eq. (24) for the tilt part
    k_heading: float = 0.5  # rad/s per rad, heading part
    ki_tilt: float = 0.2  # 1/s², bias integral gain from the tilt error
    ki_heading: float = 0.1  # 1/s², from the heading error
    k_gps: float = 0.5  # rad/s per rad, tilt from GPS velocity matching
    accel_share_with_gps: float = 0.1  # tilt-channel weight of the accelerometer while GPS aids
    ki_gps: float = 0.05
    gps_baseline: float = 1.0  # s, velocity-matching window
    realign_deg: float = 10.0  # deg; a velocity match this far off re-aligns the tilt at once
    confirm_deg: float = 5.0  # deg; the match after a re-alignment re-aligns again past this
    bias_max: float = 0.2  # rad/s, clamp on the learned bias (anti-windup)
    integrate_below: float = 0.1  # rad; larger errors do not feed the bias integral
    mag_w: Vec3 = DEFAULT_MAG_NED  # tesla, NED
    method: str = "quest"  # "quest" | "triad"
    accel_model: str = "multirotor"  # "multirotor" | "naive"
    accel_norm_tol: float = 0.1  # weight 1 − |‖f‖ − g| / (tol·g), clipped at 0
    accel_gate_deg: float = 6.0  # reject accel when its gravity direction is this far off
    reopen_s: float = 1.0  # s of rejection (with ‖f‖ ≈ g and no GPS) before the gate reopens
    accel_max: float = 160.0  # m/s², beyond this a sample is out of range
    gyro_max: float = 35.0  # rad/s
    mag_min: float = 5e-6  # tesla; a weaker field is a faulty reading
    mag_max: float = 2e-4
    converged_deg: float = 2.0  # tilt error below which the filter calls itself converged
    q0: tuple[float, float, float, float] = IDENTITY  # initial attitude
    gravity: float = GRAVITY


class ComplementaryFilter:
    """``update(frame, dt) -> Estimate``; plain floats (≈ 20–40 µs per update)."""

    def __init__(self, config: ComplementaryConfig = ComplementaryConfig()):
        if config.accel_model not in ("multirotor", "naive"):
            raise ValueError(f"accel_model must be 'multirotor' or 'naive', got "
                             f"{config.accel_model!r}")
        if config.method not in ("quest", "triad"):
            raise ValueError(f"method must be 'quest' or 'triad', got {config.method!r}")
        self.config = config
        self._cos_gate = math.cos(math.radians(config.accel_gate_deg))
        self._sin_conv = math.sin(math.radians(config.converged_deg))
        self.reset()

    def reset(self, q0: tuple[float, float, float, float] | None = None) -> None:
        self._q = tuple(self.config.q0 if q0 is None else q0)
        self._b = (0.0, 0.0, 0.0)
        self._omega = (0.0, 0.0, 0.0)
        self._t = 0.0
        self._rejected = 0
        self._last_mag = None  # T, body: the newest plausible field reading
        self._gate_closed_s = 0.0
        self._ratio = 0.0
        self._good_s = 0.0
        self._vm = VelocityMatcher(self.config.gps_baseline, self.config.gravity)
        self._gps_err = (0.0, 0.0, 0.0)  # δθ_w from the last velocity match, applied per frame
        self._gps_valid_until = -1.0
        self._realigned = 0
        self._confirming = False  # the next match checks a re-alignment

    # ------------------------------------------------------------------ update
    def update(self, frame: SensorFrame, dt: float) -> Estimate:
        c = self.config
        imu = frame.imu
        gyro, f, m = imu.gyro_b, imu.accel_b, imu.mag_b
        if not (finite(gyro) and dt > 0.0 and math.isfinite(dt)) or \
                max(abs(gyro[0]), abs(gyro[1]), abs(gyro[2])) > c.gyro_max:
            self._rejected += 1
            return self._estimate(frame.t)
        if frame.t < self._t:  # time went backwards: a stale or reordered frame
            self._rejected += 1
            return self._estimate(self._t)
        q = self._q
        g = c.gravity
        # ---- accelerometer: tilt channel weight
        w_acc = 0.0
        f_ok = finite(f)
        if f_ok:
            fn = math.sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2])
            f_ok = 0.2 * g < fn < c.accel_max
        if not f_ok:
            self._rejected += 1
        gps_recent = frame.t <= self._gps_valid_until
        if f_ok:
            if c.accel_model == "naive":
                w_acc = 1.0
            else:
                w_acc = 1.0 - abs(fn - g) / (c.accel_norm_tol * g)
                # angle between measured and predicted "down" in body axes
                d = quat_rotate_inv(q, (0.0, 0.0, 1.0))
                cosang = -(d[0] * f[0] + d[1] * f[1] + d[2] * f[2]) / fn
                self._ratio = (1.0 - cosang) / (1.0 - self._cos_gate)
                if cosang < self._cos_gate:
                    self._gate_closed_s += dt
                    if self._gate_closed_s < c.reopen_s or gps_recent or w_acc < 0.5:
                        w_acc = 0.0
                else:
                    self._gate_closed_s = 0.0
                if w_acc < 0.0:
                    w_acc = 0.0
        if gps_recent and c.accel_model == "multirotor":
            # a multirotor's accelerometer reads "level" whenever it accelerates (drag only on
            # x/y): with GPS velocity matching available, it only steadies the tilt
            w_acc *= c.accel_share_with_gps
        f_use = f if w_acc > 0.0 else quat_rotate_inv(q, (0.0, 0.0, -g))
        # ---- magnetometer
        w_mag = 0.0
        if finite(m):
            mn = math.sqrt(m[0] * m[0] + m[1] * m[1] + m[2] * m[2])
            if c.mag_min < mn < c.mag_max:
                w_mag = 1.0
                self._last_mag = m
        if w_mag == 0.0 and m is not None:
            if not (finite(m) and m == (0.0, 0.0, 0.0)):
                self._rejected += 1
        ex = ey = ez = 0.0
        if w_acc > 0.0 or w_mag > 0.0:
            mm = m if w_mag > 0.0 else quat_rotate_inv(q, c.mag_w)
            try:
                qm = accel_mag_quat(f_use, mm, c.mag_w, method=c.method, gravity=g)
            except (ValueError, ZeroDivisionError):
                qm = q
            # q̃ = q_QUEST ⊗ q̂*, flipped to q̃0 ≥ 0; e_w = 2 q̃_vec (world axes)
            qe = quat_mul(qm, (q[0], -q[1], -q[2], -q[3]))
            s = 2.0 if qe[0] >= 0.0 else -2.0
            ex, ey, ez = s * qe[1] * w_acc, s * qe[2] * w_acc, s * qe[3] * w_mag
        # ---- GPS velocity matching (tilt, delay-aligned)
        gx, gy, gz = self._gps_err if gps_recent else (0.0, 0.0, 0.0)
        # ---- correction rates (world), bias integral (body)
        cw = (c.k_tilt * ex + c.k_gps * gx, c.k_tilt * ey + c.k_gps * gy,
              c.k_heading * ez + c.k_gps * gz)
        # the integral learns only from small errors: a large one (start-up, a 90° upset)
        # is no evidence about the bias and would wind it up
        kt = c.ki_tilt if ex * ex + ey * ey < c.integrate_below ** 2 else 0.0
        kh = c.ki_heading if abs(ez) < c.integrate_below else 0.0
        kg = c.ki_gps if gx * gx + gy * gy + gz * gz < c.integrate_below ** 2 else 0.0
        iw = (kt * ex + kg * gx, kt * ey + kg * gy, kh * ez + kg * gz)
        cb = quat_rotate_inv(q, cw)
        ib = quat_rotate_inv(q, iw)
        bm = c.bias_max
        b = tuple(min(bm, max(-bm, self._b[i] - ib[i] * dt)) for i in range(3))
        self._b = b
        wx, wy, wz = gyro[0] - b[0], gyro[1] - b[1], gyro[2] - b[2]
        q = quat_mul(q, quat_exp(((wx + cb[0]) * dt, (wy + cb[1]) * dt, (wz + cb[2]) * dt)))
        n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        q = (q[0] / n, q[1] / n, q[2] / n, q[3] / n)
        if q[0] < 0.0:
            q = (-q[0], -q[1], -q[2], -q[3])
        self._q = q
        self._omega = (wx, wy, wz)
        self._t = frame.t
        # ---- specific-force integral for velocity matching, then the GPS sample
        if f_ok:
            self._vm.record(imu.t, q, f, dt)
        if frame.gps is not None and c.accel_model == "multirotor":
            self._gps(frame.gps, frame.t)
        # convergence: tilt error small by the accelerometer's own account
        tilt_err = math.hypot(ex, ey) * 0.5 if w_acc > 0.0 else None
        if tilt_err is not None:
            self._good_s = self._good_s + dt if tilt_err < self._sin_conv else 0.0
        return self._estimate(frame.t)

    def _gps(self, gps: GpsSample, now: float) -> None:
        d = self._vm.gps(gps)
        if d is None:
            return
        c = self.config
        limit = c.confirm_deg if self._confirming else c.realign_deg
        self._confirming = self._vm.mismatch_deg() > limit
        if self._confirming:
            self._realign(self._vm.realigned(self._q, self._last_mag, c.mag_w), now)
            return
        self._gps_err = d
        self._gps_valid_until = now + 0.5

    def _realign(self, q: tuple[float, float, float, float], now: float) -> None:
        """Take the attitude ``q``; GPS stays the tilt's reference (the accelerometer gated)
        through the fresh velocity-matching window."""
        c = self.config
        self._q = q
        self._vm = VelocityMatcher(c.gps_baseline, c.gravity)
        self._gps_err = (0.0, 0.0, 0.0)
        self._gps_valid_until = now + 1.5 * c.gps_baseline
        self._realigned += 1

    @property
    def realignments(self) -> int:
        return self._realigned

    def calibrate_gyro(self, bias, sigma: float) -> None:
        """The gyro bias (rad/s, body) measured at rest (gyro_rest.py): the bias now."""
        bm = self.config.bias_max
        self._b = tuple(min(bm, max(-bm, float(b))) for b in bias)

    def _estimate(self, t: float) -> Estimate:
        return Estimate(
            t=t, q_wb=self._q, omega_b=self._omega, gyro_bias_b=self._b,
            health=EstimatorHealth(converged=self._good_s > 1.0, rejected=self._rejected,
                                   innovation_ratio=self._ratio))


def for_airframe(airframe, mag_w=None) -> ComplementaryFilter:
    """The bundled ``complementary`` estimator, with the Earth field ``mag_w`` (T, NED)."""
    return ComplementaryFilter(ComplementaryConfig(**_field(mag_w)))


def _field(mag_w) -> dict:
    return {} if mag_w is None else {"mag_w": tuple(mag_w)}
