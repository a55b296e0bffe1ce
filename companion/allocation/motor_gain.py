"""On-line estimation of the per-motor gains a_i (quaternion-offboard-controller.txt, §VI.A).

Motor model (eq. 12): ``τ Ω̇_i + Ω_i = a_i f_mot(u_i, V_batt)``. Because a_i is a constant
gain in front of a linear lag, the model's speed is ``Ω̂_i = â_i Φ_i`` with

    τ Φ̇_i + Φ_i = f_mot(u_i(t − L), V_batt)

the lag run on the commands *as the motors received them*: a command answering the sample
taken at ``t_j`` acts from ``t_j + L`` (L the loop latency, DESIGN.md §Time), so Φ at a
sample time t has seen only the commands answered before ``t − L``. Φ is integrated exactly
over each interval in which one command is held (``Φ ← Φ + (1 − e^{−s/τ}) (f − Φ)``).
The adaptation (eq. 26, ``ȧ_i = K_g (Ω_i,meas − Ω̂_i)``) runs per ESC report (10 Hz, not
every frame) as a scalar Kalman update of â_i on the measurement ``r_i = Ω_i,meas / Φ_i``:

    â_i ← â_i + k (r_i − â_i),   k = P/(P + R),   P ← (1 − k) P

R from the ESC noise (``speed_noise``) and a timing error of the report (the speed change
over the last sample; reports while the speed changes by more than ``steady`` a sample are
not used). Close to the model (P at its prior ``sigma_0²``) k is also capped at the steady
rate ``K_g Ω_hover Δt`` (Δt since the previous report), so the ESC noise is averaged slowly;
two reports in a row ``fast_error`` and 5σ off the same way, the speed steady, reopen P to
the error²: a motor that is far off (a weak motor at arming) is learned from a few reports. With
Ω̂ = â Φ the error responds to â at once (the paper's Ω̂, integrated with â inside the lag,
adds the motor lag to the adaptation loop, which rings when the rate is raised).

Robustness to the loop (latency, loss, manoeuvres). The model's timing can be wrong: the
latency is measured (unknown until the plant first reports it: ``latency=None`` adapts
nothing), a command can be lost on the way, reports are 20 ms apart. So each report's R
also carries the commands' *spread* over the window that shaped it (the commands answered
from ``t_r − L − 3τ − 40 ms`` to now, each deviation ``|f_mot(u_j) − Φ|/Φ`` weighted by
``e^{−(t_r − t_j − L)/τ}``, how much of command j is left in the speed at t_r): a far-off
report (5σ) is then a mismatch no timing error explains, and a spread over ``steady_spread``
rules the fast re-learn out. A motor commanded to 0, or to 1 with its speed at the limit
``Ω_max V/V_nom``, is frozen (its speed tells nothing of a_i); while the mixer cut a wrench
the slow average stops (a weak motor saturating the mixer is still learned fast).
Commands are recorded at the sample they answered (``t_commands``: under loss the frame
gap is not ``dt``).

Report age: a transport may deliver the ESC report a sample late (the node pairs a RAW_RPM
with the next HIGHRES_IMU); the age (0–2 samples) whose model fits the reports best is used.

The paper forces K_g to zero far from the hover speed; here the weight
``w = max(0, 1 − (δ/(band · Ω_hover))²)``, ``δ = min(|Ω_meas − Ω_hover|, |Ω̂ − Ω_hover|)``,
does that smoothly: w = 0 when both the measured speed and the speed the motor is run at
(Ω̂, which a weak motor does not reach) are ``band · Ω_hover`` or more from hover. That
includes the ground: armed and spun up to take-off speed the motors are in the band, and the
gain is observable there from the ESC reports before the vehicle leaves the ground
(:attr:`MotorGainEstimator.ready`: one ESC report in which every motor's speed is steady — no
speed change over 2 % a sample, the commands' spread under ``steady_spread`` — and within
``fast_error`` of the model, every σ under ``ready_sigma``; the prior σ is under it from the
start, so a σ alone said "ready" on the first report of a spin-up, while the rotors were still
accelerating, and a 0.7 motor took off unlearned). The gains are
kept in ``[a_min, a_max]``; they start at ``initial`` (the airframe's nominal ``motor.gain``
with :meth:`MotorGainConfig.for_airframe`). The mixer then commands ``f_mot⁻¹(Ω_d / a_i)``, so
a weak motor is compensated.

Units: K_g in 1/rad (s⁻¹ per rad/s of speed error), speeds rad/s, times s.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from mavhil.airframe import Airframe

__all__ = ["MotorGainConfig", "MotorGainEstimator"]


@dataclass(frozen=True)
class MotorGainConfig:
    k_g: float  # 1/rad: the steady adaptation rate is k_g · Ω_hover (1/s)
    omega_hover: float  # rad/s
    band: float = 0.35  # fraction of hover speed beyond which adaptation stops
    a_min: float = 0.4
    a_max: float = 1.6
    initial: float = 1.0
    sigma_0: float = 0.002  # prior uncertainty of a_i (1σ): the nominal gain is trusted
    speed_noise: float = 3.0  # rad/s, 1σ of an ESC report (noise and rpm steps)
    fast_error: float = 0.05  # relative error that reopens the uncertainty (a motor changed)
    ready_sigma: float = 0.01  # every motor's 1σ under this: the gains are learned
    steady: float = 0.05  # relative speed change per sample beyond which a report is not used
    # relative spread of the commands (f_mot(u), against Φ) over the window that shaped a
    # report (latency + window_taus · τ) under which a far-off report may reopen P
    steady_spread: float = 0.1
    window_taus: float = 3.0  # motor time constants in the steadiness window
    window_margin: float = 0.04  # s added to it (the latency's and the report's timing)

    @staticmethod
    def for_airframe(airframe: Airframe, rate: float = 1.0, **kw) -> "MotorGainConfig":
        """K_g = rate / Ω_hover (rate in 1/s); the gains start at the airframe's motor.gain."""
        wh = airframe.hover_omega()
        kw.setdefault("initial", airframe.motor.gain)
        return MotorGainConfig(k_g=rate / wh, omega_hover=wh, **kw)


class MotorGainEstimator:
    """``update(commands, omega_meas, v_batt, dt, t=None, latency=0.0) -> gains``.

    ``gains`` a tuple of â_i, ``sigma`` their 1σ; ``ready`` True once one ESC report agreed
    with the model on every motor, steady and within ``fast_error``, with every σ under
    ``ready_sigma`` (since the last :meth:`reset`; the module docstring).
    """

    def __init__(self, airframe: Airframe, config: MotorGainConfig):
        self.airframe = airframe
        self.config = config
        self._motor = airframe.motor
        self._v_nom = airframe.battery.nominal_v
        self.n = airframe.n_rotors
        self.reset()

    def reset(self) -> None:
        c = self.config
        self.a = [c.initial] * self.n
        self.p = [c.sigma_0 ** 2] * self.n  # variance of â_i
        self.phi: list[float] | None = None  # rad/s, the lag of f_mot(u(t − L)), Ω̂ = â Φ
        self._sent: deque = deque(maxlen=32)  # (t_answered, f_mot(u_i) per motor)
        # every command of the last window: (t_answered, f_mot(u_i), at a limit per motor)
        self._window: deque = deque(maxlen=256)
        self._t: float | None = None  # s, the sample time Φ belongs to
        self._t_report = 0.0  # s, the sample time of the last ESC report used
        self._clock = 0.0  # s, the last sample time (counted in dt without ``t``)
        self.ready = False
        self.innovation: list[float] | None = None  # rad/s, Ω_meas − Ω̂ at the last report
        self._hist: deque = deque(maxlen=3)  # Φ at the last samples, newest first
        self._age_fit = [0.0, 0.0, 0.0]  # forgotten squared report errors per age (samples)
        self.report_age = 0  # samples: how old the ESC reports appear to be
        self._fit_latency = 0.0  # s, the latency the age fits were made with
        self._reports = 0
        self._far = [0.0] * self.n  # the last report's error when it was far off, else 0
        self.spread: list[float] | None = None  # the commands' spread at the last report

    def lost_track(self, omega_hover: float, off: float = 0.3) -> bool:
        """True when the last ESC report has all motors but one ``off`` · Ω_hover or more from
        the model: not a motor's gain (that is one motor) but commands the motors never got —
        lost on the radio, or the vehicle flying by itself (sitl/command_loss.py)."""
        e = self.innovation
        if e is None:
            return False
        return sum(abs(d) > off * omega_hover for d in e) >= max(1, self.n - 1)

    def resync(self) -> None:
        """Forget the command history the model ran on and start it again from the next ESC
        report (as at the first one); the gains learned so far stay."""
        self.phi = None
        self._sent.clear()
        self._window.clear()
        self._hist.clear()
        self._t = None
        self.innovation = None

    @property
    def gains(self) -> tuple[float, ...]:
        return tuple(self.a)

    @property
    def sigma(self) -> tuple[float, ...]:
        return tuple(math.sqrt(p) for p in self.p)

    def _f(self, commands, v: float) -> tuple[float, ...]:
        speed, vn = self._motor.speed, self._v_nom
        return tuple([speed(u, v, vn) for u in commands])

    def _advance(self, t0: float, t1: float, latency: float) -> None:
        """Φ from t0 to t1, piecewise with the command in effect (answered ≤ τ − latency)."""
        tau, phi, sent = self._motor.tau, self.phi, self._sent
        while len(sent) > 1 and sent[1][0] + latency <= t0 + 1e-9:
            sent.popleft()  # superseded before t0
        t = t0
        while t < t1 - 1e-12:
            f, t_next = None, t1  # the newest command with t_answered + latency ≤ t
            for ta, fa in sent:
                if ta + latency <= t + 1e-9:
                    f = fa
                else:
                    t_next = min(t1, ta + latency)
                    break
            if f is not None:  # else nothing sent has reached the motors: they hold their speed
                k = 1.0 - math.exp(-(t_next - t) / tau)
                for i in range(self.n):
                    phi[i] += k * (f[i] - phi[i])
            t = t_next

    def _shaping(self, t_r: float, latency: float, phi):
        """How far the speeds reported at ``t_r`` can be from the model for reasons of timing.

        Over the commands that shaped them (answered from ``t_r − L − W`` on, W =
        ``window_taus`` τ + ``window_margin``, up to the newest, and the one in effect when
        the window opens), per motor the largest ``w_j |f_mot(u_j) − Φ| / Φ``, where
        ``w_j = e^{−(t_r − t_j − L)/τ}`` (1 for a command not yet acting at ``t_r``) is how
        much of command j is left in the speed at ``t_r``: a command lost on the way, or
        applied earlier or later than the model has it, moves the speed by at most that.
        Also per motor whether a command was at 0 or 1, and whether the mixer cut a wrench.
        """
        c, n, tau = self.config, self.n, self._motor.tau
        start = t_r - latency - c.window_taus * tau - c.window_margin
        win = self._window
        while len(win) > 1 and win[1][0] <= start - 1.0:
            win.popleft()  # long gone (kept a second beyond the window: latency changes)
        spread, limit, cut = [0.0] * n, [False] * n, False
        j0 = 0
        for j, entry in enumerate(win):
            if entry[0] < start:
                j0 = j  # the command in effect when the window opens
        for j in range(j0, len(win)):
            ta, f, lim, sat = win[j]
            cut = cut or sat
            age = t_r - ta - latency
            w = 1.0 if age <= 0.0 else math.exp(-age / tau)
            for i in range(n):
                p = phi[i]
                d = w * abs(f[i] - p) / p if p > 0.0 else math.inf
                if d > spread[i]:
                    spread[i] = d
                if lim[i]:
                    limit[i] = True
        return spread, limit, cut

    def update(self, commands, omega_meas, v_batt: float | None, dt: float,
               t: float | None = None, latency: float | None = 0.0, *,
               t_commands: float | None = None, saturated: bool = False) -> tuple[float, ...]:
        """Advance Φ over the last ``dt`` and adapt on a new ESC report.

        ``commands`` (u_i, 0..1, or None before anything was sent) answered the previous
        sample; without ``t`` they are taken to have acted over the whole last ``dt`` (no
        latency). With ``t`` (s, the plant time of the sample ``omega_meas`` belongs to) and
        ``latency`` (s, the measured loop latency: sample → command applied), ``commands`` are
        recorded as answering ``t_commands`` (s, the sample they answered; ``t − dt`` if not
        given) and act from ``t_commands + latency``. ``latency`` None: not measured yet — Φ
        runs as if 0 and â_i is left alone (the model's timing is unknown). ``saturated``:
        the mixer cut the wrench these commands came from; while such a command (or one at 0
        or 1) shaped a report, that report adapts nothing. ``omega_meas`` (rad/s per motor)
        may be None when no ESC report arrived: then Φ still advances and â_i is left alone.
        """
        c = self.config
        v = self._v_nom if v_batt is None else v_batt
        if t is None:
            t = self._clock + dt
            latency = 0.0
        known = latency is not None
        latency = latency if known else 0.0
        self._clock = t
        if commands is not None:  # None: nothing sent yet (the motors keep what they had)
            ta = t - dt if t_commands is None else t_commands
            f = self._f(commands, v)
            self._sent.append((ta, f))
            self._window.append((ta, f, tuple([u <= 0.0 or u >= 1.0 for u in commands]),
                                 bool(saturated)))
        if self.phi is None:  # start the model from the first report (Ω̂ = Ω_meas)
            if omega_meas is not None:
                self.phi = [w / a for w, a in zip(omega_meas, self.a)]
                self._t = self._t_report = t
                self._hist.appendleft((t, list(self.phi)))
            return self.gains
        t0 = self._t if self._t is not None and self._t < t else t - dt
        self._advance(t0, t, latency)
        self._t = t
        hist = self._hist
        hist.appendleft((t, list(self.phi)))  # Φ at this sample, the one before, ...
        if omega_meas is None:
            return self.gains
        span, self._t_report = t - self._t_report, t
        # which sample the report belongs to: a transport may deliver it a frame late (the
        # node pairs a RAW_RPM with the next HIGHRES_IMU); the age whose model fits the
        # reports best (squared error, exponentially forgotten) is used
        fits = self._age_fit
        if known and abs(latency - self._fit_latency) > 0.5 * dt:
            # the latency changed (or became known): the model's timing moved, and with it
            # which age fits; what was learned about the ages before goes
            self._fit_latency = latency
            fits[:] = [0.0] * len(fits)
        for j in range(len(hist)):
            err = sum((w - a * p) ** 2 for w, a, p in zip(omega_meas, self.a, hist[j][1]))
            fits[j] = 0.8 * fits[j] + err
        self._reports += 1
        best = min(range(len(hist)), key=fits.__getitem__)
        if fits[best] < 0.5 * fits[min(self.report_age, len(hist) - 1)]:
            self.report_age = best  # clearly better: switch
        age = min(self.report_age, len(hist) - 1)
        t_r, phi_now = hist[age]
        phi_prev = hist[age + 1][1] if age + 1 < len(hist) else phi_now
        self.innovation = [w - a * p for w, a, p in zip(omega_meas, self.a, phi_now)]
        if not known:
            self._far = [0.0] * self.n
            return self.gains  # the model's timing is not known: nothing to learn from
        spread, limit, cut = self._shaping(t_r, latency, phi_now)
        self.spread = spread
        w_top = self._motor.speed(1.0, v, self._v_nom)  # rad/s, the speed at full command
        wh, band = c.omega_hover, c.band * c.omega_hover
        rate_dt = c.k_g * wh * span  # the steady gain per report
        agree = True
        for i in range(self.n):
            wm, phi = omega_meas[i], phi_now[i]
            # near hover: the measured speed, or the speed the motor is run at (Ω̂ = â Φ; a
            # weak motor on the ground at take-off thrust turns well below the band)
            d = min(abs(wm - wh), abs(self.a[i] * phi - wh)) / band
            weight = 1.0 - d * d
            # saturated: commanded to 0 (the ESC may stop or idle the motor) or to 1 with the
            # measured speed at the motor's limit (Ω_max V/V_nom, which a strong motor does not
            # pass); a weak motor at full command, well under it, is still learned from
            held = limit[i] and (phi < 0.5 * w_top or wm > (1.0 - c.fast_error) * w_top)
            if weight <= 0.0 or phi <= 0.0 or held:
                agree = False  # far from hover, or the motor saturated: frozen
                self._far[i] = 0.0
                continue
            # the report as a measurement of a_i: r = Ω_meas / Φ, variance R from the ESC noise,
            # a timing error of up to two samples (the speed change over the last one) and
            # of the latency (the commands' spread over the window that shaped the report);
            # none while the speed changes by more than ``steady`` a sample
            r_noise = (c.speed_noise / phi) ** 2
            change = (phi - phi_prev[i]) / phi
            if abs(change) > c.steady:
                agree = False  # speeding up or down: the lag model's timing is not trusted
                self._far[i] = 0.0
                continue
            r_var = (r_noise + 4.0 * change * change + spread[i] * spread[i]) / weight
            e = wm / phi - self.a[i]
            q = r_noise * (c.k_g * wh * span) ** 2 if rate_dt > 0.0 else 0.0
            p = self.p[i] + q
            # far off (fast_error and 5σ) with the commands steady over the whole window that
            # shaped the report (so the mismatch is no transient the model's timing misplaced)
            far = (abs(e) > c.fast_error * self.a[i] and e * e > 25.0 * r_var
                   and abs(change) < 0.02 and spread[i] < c.steady_spread)
            # twice in a row, the same way: reopen
            if far and self._far[i] * e > 0.0:
                p = max(p, e * e)
            self._far[i] = e if far else 0.0
            k = p / (p + r_var)
            if p <= 4.0 * c.sigma_0 ** 2:
                # close to the model: average slowly (ESC noise), not at all while the mixer
                # cut the wrench (a manoeuvre at the limits; a motor too weak for its share is
                # still learned above, from steady reports far off)
                k = 0.0 if cut else min(k, rate_dt)
            a = self.a[i] + k * e
            self.a[i] = c.a_min if a < c.a_min else c.a_max if a > c.a_max else a
            self.p[i] = (1.0 - k) * p
            steady = abs(change) < 0.02 and spread[i] < c.steady_spread
            if self.p[i] > c.ready_sigma ** 2 or not steady or abs(e) > c.fast_error * self.a[i]:
                agree = False  # still uncertain, settling, or off the model
        if agree:
            self.ready = True
        return self.gains
