"""The plant's I/O edge: the vehicle socket, the truth monitor, and the two clocks.

- real time: frame k is due at ``t0 + k T / speed`` on the monotonic wall clock (no drift from
  sleeping fixed intervals); between frames the physics catches up with the wall clock every
  couple of steps (never ahead of it), the lateness of each frame is measured; bytes from the
  companion enter the radio at the plant time they arrive, read as soon as they do.
- lockstep: the plant advances until the radio delivers a frame carrying a new HIGHRES_IMU,
  writes it, and waits (up to ``lockstep_timeout_s`` of wall time, else the frame counts as
  lost) for the setpoint that answers it; all emulated delays are plant time, so a flight is
  deterministic under a seed and runs as fast as the CPU allows.

All loops are bounded by ``duration_s`` of plant time (or run until ``stop()``).
"""

from __future__ import annotations

import math
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Callable

from mavhil import wire
from mavhil.heap import frozen_heap
from mavhil.link import Codec, Link
from mavhil.link.wait import wait_readable
from mavhil.window import window
from sitl.endpoint import PlantEndpoint

__all__ = ["ServerStats", "SitlServer"]

#: real time: between frames the physics catches up with the wall clock at least every this
#: many steps (2 ms at 1 kHz)
CATCH_UP_STEPS = 2
#: real time: how long (in ``spin_s``) the plant polls for the companion's answer after an
#: up-link delivery; the answer takes 0.5–1.5 ms here, and the polling ends when it comes
ANSWER_SPINS = 3


@dataclass
class ServerStats:
    frames: int = 0
    lockstep_timeouts: int = 0  # frames whose answer did not come within the timeout
    lateness: deque = field(default_factory=window)  # s, real time: frame start − due
    wall_s: float = 0.0
    # (time_usec answered, plant time the setpoint's bytes were read) per setpoint, when the
    # server records arrivals: the loop latency without the radio and the 1 ms physics step
    arrivals: list[tuple[int, float]] = field(default_factory=list)


class SitlServer:
    def __init__(self, endpoint: PlantEndpoint, link: Link, *, truth: Link | None = None,
                 clock: str = "realtime", speed: float = 1.0, lockstep_timeout_s: float = 1.0,
                 duration_s: float | None = None, record_arrivals: bool = False,
                 spin_s: float = 0.0, on_frame: Callable[[], None] | None = None):
        if clock not in ("realtime", "lockstep"):
            raise ValueError(f"clock must be realtime or lockstep, got {clock!r}")
        if not speed > 0:
            raise ValueError(f"speed must be > 0, got {speed!r}")
        self.endpoint, self.link, self.truth = endpoint, link, truth
        self.clock, self.speed = clock, float(speed)
        self.lockstep_timeout_s = lockstep_timeout_s
        self.duration_s = duration_s
        self.record_arrivals = record_arrivals
        self.spin_s = spin_s
        self.on_frame = on_frame  # called after each frame has gone out (a scripted flight's turn)
        self._answer_until: float | None = None  # real time: poll for an answer until then
        self.stats = ServerStats()
        # looks ahead at what the companion sent, to know when a lockstep frame is answered;
        # with signing it checks signatures too, so only an authentic setpoint releases a frame.
        # Datagrams are looked at with the endpoint's own codec (Codec.peek: parsed once, on
        # arrival, and only accounted when the radio delivers them); a stream's chunks (TCP,
        # serial: a packet may span two reads) with this streaming codec of its own.
        self._peek = Codec(0, 0, link.codec.signing)
        self._datagrams = link.codec.datagrams
        self._stopped = False
        self._t0_wall: float | None = None  # real time: wall time of plant time 0

    def stop(self) -> None:
        self._stopped = True

    def _done(self) -> bool:
        d = self.duration_s
        return self._stopped or (d is not None and self.endpoint.t >= d - 1e-9)

    def run(self) -> ServerStats:
        start = time.monotonic()
        try:
            with frozen_heap():  # mavhil/heap.py: no full collection of the start-up heap
                if self.clock == "lockstep":
                    self._run_lockstep()
                else:
                    self._run_realtime()
        finally:
            self.stats.wall_s = time.monotonic() - start
        return self.stats

    # ------------------------------------------------------------ lockstep

    def _run_lockstep(self) -> None:
        ep = self.endpoint
        period = ep.frame_period
        k = round(ep.t / period)
        while not self._done():
            self._frame()
            k += 1
            t_next = k * period
            while ep.t < t_next - 1e-9:
                deliveries = ep.advance_to(t_next, stop_at_frame=True)
                for d in deliveries:
                    self.link.send_bytes(d.data)
                anchor = deliveries[-1].frame_usec if deliveries else None
                if not self._read(wait=0.0, answer_usec=anchor) and anchor is not None:
                    self._await_answer(anchor)

    def _await_answer(self, usec: int) -> None:
        deadline = time.monotonic() + self.lockstep_timeout_s
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                self.stats.lockstep_timeouts += 1
                return
            if self._read(wait=remaining, answer_usec=usec):
                return

    # ------------------------------------------------------------ real time

    def _run_realtime(self) -> None:
        ep = self.endpoint
        period = ep.frame_period
        self._t0_wall = t0_wall = time.monotonic() - ep.t / self.speed
        k = round(ep.t / period)
        while not self._done():
            t_frame = k * period
            while True:  # between frames: deliver up-link bytes, read the companion
                plant_now = (time.monotonic() - t0_wall) * self.speed
                for d in ep.deliver_up(plant_now):
                    self.link.send_bytes(d.data)
                    self._answer_until = time.monotonic() + ANSWER_SPINS * self.spin_s
                if plant_now >= t_frame:
                    break
                self._between_frames(plant_now, t_frame)
            self.stats.lateness.append((plant_now - t_frame) / self.speed)
            for d in ep.advance_to(t_frame):
                self.link.send_bytes(d.data)
            self._frame()
            k += 1

    def _between_frames(self, plant_now: float, t_frame: float) -> None:
        """Real time, before the frame at plant time ``t_frame``: catch the physics up with
        the wall clock, then wait, reading the companion, until the next thing is due: the
        frame, the next catch-up, or the up link's next delivery. Within ``spin_s`` of that
        delivery the physics waits instead, as it would hold the delivery up."""
        ep = self.endpoint
        due = ep.radio.up.next_due()
        wake = t_frame
        if due is None or due - plant_now > self.spin_s * self.speed:
            self._catch_up(min(plant_now, t_frame))
            wake = min(wake, ep.t + CATCH_UP_STEPS * ep.plant.dt)
        if due is not None:
            wake = min(wake, due)
        # the wait runs to the wall time of wake from now: the catch-up took time
        self._read(wait=max(0.0, self._t0_wall + wake / self.speed - time.monotonic()),
                   now=self._wall_now, spin=self._spin_window(due))

    def _spin_window(self, due: float | None) -> tuple[float | None, float | None]:
        """Real time: the wall times to poll between in the next wait: while an answer is
        awaited, from now to the end of its window; else ``spin_s`` either side of the up
        link's next delivery (plant time ``due``: a wait that ends at it then ends polling,
        not in a sleep that overshoots by a wake-up); (None, None): sleep."""
        if not self.spin_s > 0.0:
            return None, None
        now = time.monotonic()
        if self._answer_until is not None and now < self._answer_until:
            return now, self._answer_until
        if due is None:
            return None, None
        due_wall = self._t0_wall + due / self.speed
        return due_wall - self.spin_s, due_wall + self.spin_s

    def _catch_up(self, t: float) -> None:
        """Run the physics up to the last whole step before plant time ``t`` (never ahead of
        the wall clock), so that at the frame only a step or two is left: the plant is then
        seldom busy when a setpoint arrives, and reads it at once."""
        ep = self.endpoint
        dt = ep.plant.dt
        target = math.floor(t / dt + 1e-9) * dt
        if target > ep.t + 1e-9:
            for d in ep.advance_to(target):
                self.link.send_bytes(d.data)

    # ------------------------------------------------------------ both

    def _frame(self) -> None:
        ep = self.endpoint
        ep.frame()
        self.stats.frames += 1
        self.link.flush()  # the tlog holds every frame as it goes out
        for note in self.link.take_notes():  # a TCP or serial peer lost or back
            print(f"sitl: {note}", file=sys.stderr)
        if self.truth is not None:
            self._send_truth()
        if self.on_frame is not None:
            self.on_frame()

    def _wall_now(self) -> float:
        """Real time: the plant time of the wall clock's now."""
        return (time.monotonic() - self._t0_wall) * self.speed

    def _read(self, wait: float, now=None, answer_usec: int | None = None,
              spin=(None, None)) -> bool:
        """Read what the companion sent; True if it holds the setpoint answering answer_usec.

        Bytes enter the down channel at ``now``: a plant time, or a callable giving it (real
        time: read after the wait, so an answer is stamped when it arrived, not when the wait
        began); None: the plant's time (lockstep). ``spin``: the wall times to poll between
        in the wait (wait_readable)."""
        transport = self.link.transport
        chunks = transport.read()
        if not chunks and wait > 0.0:
            if wait_readable([transport.fileno()], wait, *spin):
                chunks = transport.read()
        if chunks:
            self._answer_until = None
        answered = False
        t = self.endpoint.t if now is None else now() if callable(now) else now
        for data in chunks:  # a udpin transport reads its peer's only (mavhil/link/peers.py)
            self.endpoint.receive(data, t)
            answered = self._arrived(data, t, None if answered else answer_usec) or answered
        return answered

    def _arrived(self, data: bytes, t: float, answer_usec: int | None) -> bool:
        """Bytes that entered the down channel at ``t``: True if they answer ``answer_usec``
        (None: not asked); records their setpoints' arrivals when asked to."""
        if answer_usec is None and not self.record_arrivals:
            return False
        msgs = self._look(data)
        if self.record_arrivals:
            self._record_arrivals(msgs, t)
        return answer_usec is not None and self._answered(msgs, answer_usec)

    def _look(self, data: bytes) -> list:
        """The messages in what the companion sent (parsed once: see ``_peek``)."""
        return self.endpoint.codec.peek(data) if self._datagrams else self._peek.decode(data)

    def _record_arrivals(self, msgs: list, t: float) -> None:
        for msg in msgs:
            kind = msg.get_type()
            if kind == "HIL_ACTUATOR_CONTROLS":
                self.stats.arrivals.append((msg.time_usec, t))
            elif kind == "SET_ATTITUDE_TARGET":
                self.stats.arrivals.append((msg.time_boot_ms * 1000, t))

    @staticmethod
    def _answered(msgs: list, usec: int) -> bool:
        for msg in msgs:
            kind = msg.get_type()
            if kind == "HIL_ACTUATOR_CONTROLS" and msg.time_usec >= usec:
                return True
            if kind == "SET_ATTITUDE_TARGET" and msg.time_boot_ms * 1000 >= usec - 999:
                return True
        return False

    def _send_truth(self) -> None:
        tr = self.endpoint.plant.truth()
        mav = self.truth.mav
        lat, lon, alt = self.endpoint.config.home.to_geodetic(tr.p_w)
        f = tr.f_b
        mg = 1000.0 / 9.80665
        self.truth.send_many([
            mav.hil_state_quaternion_encode(
                wire.usec(tr.t), tr.q_wb, tr.omega_b[0], tr.omega_b[1], tr.omega_b[2],
                lat, lon, alt, round(tr.v_w[0] * 100), round(tr.v_w[1] * 100),
                round(tr.v_w[2] * 100), 0, 0, round(f[0] * mg), round(f[1] * mg),
                round(f[2] * mg)),
            mav.local_position_ned_encode(wire.msec(tr.t), *tr.p_w, *tr.v_w),
        ])
