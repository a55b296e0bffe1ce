"""MotorGainEstimator against a delayed first-order motor: latency, loss, manoeuvres, saturation.

The motors here are the plant's model (sitl/motors.py, open loop): ``τ Ω̇ + Ω = Ω*``,
``Ω* = min(a_i f_mot(u_i, V_nom), Ω_max) V/V_nom``, each command applied ``latency`` after the
sample it answers (integrated exactly between commands). Frames every 20 ms; ESC reports
(σ = 2 rad/s, seeded) at 10 Hz, sampled with the frame they come with.
"""

import math

import numpy as np
import pytest

from companion.allocation import MotorGainConfig, MotorGainEstimator

FRAME = 0.02


class DelayedMotors:
    def __init__(self, airframe, gains, omega0, v_batt):
        self.m, self.vn, self.v = airframe.motor, airframe.battery.nominal_v, v_batt
        self.a = list(gains)
        self.omega = list(omega0)
        self.target = list(omega0)
        self.t = 0.0
        self.pending: list = []  # (t_apply, commands), in order

    def _target(self, u):
        m, vn = self.m, self.vn
        return [min(a * m.speed(x, vn, vn), m.omega_max) * self.v / vn for a, x in zip(self.a, u)]

    def advance(self, t_end):
        while self.t < t_end - 1e-12:
            t_next = t_end
            if self.pending and self.pending[0][0] <= self.t + 1e-12:
                self.target = self._target(self.pending.pop(0)[1])
                continue
            if self.pending:
                t_next = min(t_end, self.pending[0][0])
            k = 1.0 - math.exp(-(t_next - self.t) / self.m.tau)
            self.omega = [w + k * (c - w) for w, c in zip(self.omega, self.target)]
            self.t = t_next


def _fly(airframe, a_true, commands, seconds, *, latency=0.04, told=0.04, v_scale=1.0,
         lost=lambda k: False, est=None, seed=1, t0=0.0):
    """Run the loop for ``seconds``; ``commands(t)`` the commands answering the frame at t;
    ``told`` the latency the estimator is given (None: unknown); ``lost(k)`` frame k lost
    both ways (no update, no command). Returns the estimator and the innovations seen."""
    rng = np.random.default_rng(seed)
    v = airframe.battery.nominal_v * v_scale
    if est is None:
        est = MotorGainEstimator(airframe, MotorGainConfig.for_airframe(airframe, rate=0.05))
    u0 = commands(t0)
    vn = airframe.battery.nominal_v
    plant = DelayedMotors(airframe, a_true, [min(a * airframe.motor.speed(x, vn, vn),
                                                 airframe.motor.omega_max) * v / vn
                                             for a, x in zip(a_true, u0)], v)
    plant.t = t0
    last_u, last_t, innov = None, None, []
    for k in range(int(round(seconds / FRAME))):
        t = t0 + k * FRAME
        plant.advance(t)
        if lost(k):
            continue
        report = None
        if k % 5 == 0:
            report = tuple(w + 2.0 * z for w, z in zip(plant.omega, rng.standard_normal(4)))
        dt = FRAME if last_t is None else min(0.1, t - last_t)
        est.update(last_u, report, v, dt, t=t, latency=told, t_commands=last_t)
        if report is not None and est.innovation is not None and k > 50:
            innov.append(max(abs(x) for x in est.innovation))
        last_u, last_t = commands(t), t
        plant.pending.append((t + latency, last_u))
    return est, innov


def _hover_u(airframe, a=(1.0, 1.0, 1.0, 1.0)):
    vn = airframe.battery.nominal_v
    wh = airframe.hover_omega()
    return tuple(airframe.motor.command(wh / ai, vn, vn) for ai in a)


def test_nothing_is_learned_before_the_latency_is_known(quad):
    """A 0.7 motor: with the latency unknown (None) the gains stay at the nominal 1 and the
    estimator is not ready; told the latency, it learns â₁ ≈ 0.7 within a second."""
    u = _hover_u(quad)
    a_true = (0.7, 1.0, 1.0, 1.0)
    est, _ = _fly(quad, a_true, lambda t: u, 1.0, told=None)
    assert est.gains == (1.0, 1.0, 1.0, 1.0)
    assert not est.ready
    est, _ = _fly(quad, a_true, lambda t: u, 1.0, est=est, t0=1.0)
    np.testing.assert_allclose(est.gains, a_true, atol=0.01)
    assert est.ready


@pytest.mark.parametrize("told", [0.12, 0.0])
def test_a_manoeuvre_with_the_latency_misjudged_leaves_healthy_gains_alone(quad, told):
    """Healthy motors, 120 ms of loop latency, differential commands swinging ±20 % at 2 Hz
    and ±10 % at 0.4 Hz (a manoeuvre). Told nothing of the latency, the model's speeds are off
    by > 10 % at times (≈ 2 reports in a row far off the same way: the estimator without the
    steadiness window moved the gains by 9 %); the commands are never steady over the window
    that shaped a report, so no fast re-learn: every gain stays within 1 % of 1."""
    base = _hover_u(quad)

    def commands(t):
        s = 0.2 * math.sin(2 * math.pi * 2.0 * t) + 0.1 * math.sin(2 * math.pi * 0.4 * t)
        return (base[0] * (1 + s), base[1] * (1 - s), base[2] * (1 + s), base[3] * (1 - s))

    est, innov = _fly(quad, (1.0,) * 4, commands, 6.0, latency=0.12, told=told)
    np.testing.assert_allclose(est.gains, 1.0, atol=0.01)
    if told == 0.0:
        assert max(innov) > 0.08 * quad.hover_omega()  # the mismatch was there


def test_bursty_loss_with_steady_commands_keeps_the_gains(quad):
    """20 % of the frames lost in 200 ms bursts (both ways), hover commands with a slow
    ±5 % swing: the commands are recorded at the samples they answered (t_commands), not
    ``t − dt`` (dt capped at 0.1 s by the node), so the gains stay within 1 %."""
    base = _hover_u(quad)

    def commands(t):
        s = 0.05 * math.sin(2 * math.pi * 0.3 * t)
        return (base[0] * (1 + s), base[1], base[2] * (1 - s), base[3])

    est, _ = _fly(quad, (1.0,) * 4, commands, 8.0, latency=0.04,
                  lost=lambda k: (k // 10) % 5 == 3)
    np.testing.assert_allclose(est.gains, 1.0, atol=0.01)


def test_a_weak_motor_at_full_command_is_learned(quad):
    """Motor 1 at a = 0.7 commanded to 1 (its speed 0.7 Ω_max, well under the limit): the
    command is saturated but the speed is not, so â₁ is learned."""
    u = _hover_u(quad)
    u = (1.0,) + u[1:]
    est, _ = _fly(quad, (0.7, 1.0, 1.0, 1.0), lambda t: u, 2.0)
    assert est.gains[0] == pytest.approx(0.7, abs=0.01)


def test_a_strong_motor_at_its_speed_limit_is_frozen(quad):
    """Motor 1 at a = 1.2 (learned: the estimator starts there) commanded to 1 on a 5 %
    sagged battery: it turns at the limit Ω_max V/V_nom (1.32 Ω_hover, inside the adaptation
    band), which the model's 1.2 f_mot(1) overshoots by 20 %. Saturated, the reports tell
    nothing of a₁: â₁ stays 1.2 (unfrozen it would be pulled to 1)."""
    est = MotorGainEstimator(quad, MotorGainConfig.for_airframe(quad, rate=0.05, initial=1.2))
    u = (1.0,) + _hover_u(quad, (1.2,) * 4)[1:]
    est, _ = _fly(quad, (1.2,) * 4, lambda t: u, 3.0, v_scale=0.95, est=est)
    assert est.gains[0] == pytest.approx(1.2, abs=0.005)
