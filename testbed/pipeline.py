"""A lockstep flight over UDP with the plant and the companion in two processes, overlapped.

In lockstep the plant waits for the setpoint that answers each sensor frame. But both radio
directions have a latency, and that is slack two processes can use (the lookahead of
conservative parallel discrete-event simulation, Chandy–Misra):

- **down**: a setpoint the companion sends at plant time ``T`` enters the down channel at ``T``
  and cannot reach the plant before ``T + L_down`` (``sitl/radio.py``: jitter and the baud limit
  only add). So the plant need not wait at ``T``: it runs its physics up to the last step before
  ``T + L_down`` while the companion computes, then puts the setpoint into the channel with the
  time ``T`` it would have had.
- **up**: no packet the plant sends from the next frame on can arrive before that frame plus
  ``L_up``, so once a frame is sampled the up channel's copies in flight already say which
  datagrams the companion will be handed up to the next frame, and at which plant times. They
  are told to the companion then (and checked against the real deliveries when the plant gets
  there), so it works on a frame while the plant flies towards the frame's delivery.

Neither changes a number: the flight is the same, step for step, as the in-process one; only
the two programs' work runs on two cores at once.

What keeps it exact:

- **the companion's inputs in order.** The companion (a :class:`CompanionNode`, built by the
  composition root, companion/assembly.py, from the flight's spec) runs in a child process that services only when the parent tells it
  to, one *step* at a time, with the step's clock (plant time, as the in-process flight sets it)
  and the number of datagrams it must have received on each link by then (the sockets' queues
  hold datagrams the parent sent ahead, for later steps; a gate holds those back). A step is
  issued where the in-process flight runs the companion: after a frame's sensor data is
  delivered, and at each ground-station turn.
- **its outputs stamped with the reference times.** After each step the child reports how many
  datagrams it has sent on each link. Datagrams to the plant enter the down channel at the plant
  time of the first *read point* after their step (where the in-process plant reads its link:
  each return of ``advance_to``); datagrams to the ground station are recorded with the clock of
  the ground-station step that follows them, as the in-process ground station records them.
- **nothing the plant does before ``T + L_down`` depends on them**: the channel's ``send`` is
  the only call that changes its state, and the sends happen in the same order with the same
  times. One exception: RADIO_STATUS reports the down channel's losses, so with a lossy or
  corrupting down link the plant waits for pending setpoints before it samples a frame.

With no latency nothing overlaps and the parent waits at each read point, as a plain lockstep
plant does; a corrupting up link is not told ahead (only decoding a damaged copy says whether it
still carries its IMU). The parent ↔ child control pipe carries fixed-size records
(:data:`STEP`, :data:`REPORT`) and one JSON report at the end.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import os
import select
import struct
import threading
import time
import traceback
from collections import deque
from dataclasses import dataclass, field

from companion.assembly import CompanionSpec, build_node
from mavhil.heap import frozen_heap
from mavhil.link import open_link
from sitl.server import SitlServer

__all__ = ["ChildSpec", "CompanionChild", "Gate", "PipelinedServer"]

#: parent → child: clock [s] (NaN: stop), vehicle datagrams received by then, GCS datagrams
STEP = struct.Struct("<dII")
#: child → parent after a step: vehicle datagrams sent so far, GCS datagrams sent so far; or
#: (:data:`JSON`, n) followed by n bytes of JSON (the ports, the final figures, an error)
REPORT = struct.Struct("<II")
JSON = 0xFFFFFFFF
WAIT_S = 10.0  # wall time a side may wait for the other before the flight fails


class Gate:
    """A transport wrapper that counts what is written and holds back what is read:
    ``read()`` returns only datagrams up to the count :meth:`allow` released, after
    :meth:`fill` has taken them from the socket. Everything else is the wrapped transport's."""

    def __init__(self, inner):
        self.inner = inner
        self.written = 0
        self.received = 0
        self._held: deque[bytes] = deque()
        self._allowed = 0
        self._taken = 0

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def take_notes(self) -> list[str]:  # a few times a frame: not through __getattr__
        return self.inner.take_notes()

    def write(self, buf) -> bool:
        ok = self.inner.write(buf)
        self.written += bool(ok)
        return ok

    def fill(self, total: int, deadline: float) -> None:
        """Read from the socket until ``total`` datagrams have arrived (or raise at deadline)."""
        while self.received < total:
            chunks = self.inner.read()
            if not chunks:
                remaining = deadline - time.monotonic()
                if remaining <= 0.0:
                    raise TimeoutError(f"{self.received} of {total} datagrams arrived")
                select.select([self.inner.fileno()], [], [], remaining)
                continue
            self._held.extend(chunks)
            self.received += len(chunks)

    def allow(self, total: int) -> None:
        self._allowed = total

    def read(self) -> list[bytes]:
        n = min(self._allowed - self._taken, len(self._held))
        self._taken += n
        return [self._held.popleft() for _ in range(n)]


# ---------------------------------------------------------------- the child


@dataclass(frozen=True)
class ChildSpec:
    """What the child builds: the companion, the tlog paths of its links by role ("vehicle",
    "gcs"), its polling window (real time)."""

    companion: CompanionSpec
    tlogs: dict = field(default_factory=dict)
    spin_s: float = 0.0


def _child_main(spec: ChildSpec, control, reports, driven: bool, parent_ends=()) -> None:
    """The companion process: builds the node, sends its ports, then serves, ``driven`` step
    by step (lockstep) or freely on its own monotonic clock, as ``mavhil companion`` does (real
    time). The two pipes (multiprocessing Connections, so that a spawned child gets them too)
    carry raw fixed-size records on their descriptors: a tenth of the cost of their own
    framing. A forked child first closes its copies of the parent's ends (``parent_ends``), so
    that it sees the end of the control pipe as soon as the parent closes it or dies."""
    for end in parent_ends:
        end.close()
    os.set_blocking(control.fileno(), False)  # _read_exact reads first
    links = [open_link("udpin:127.0.0.1:0", source_system=1, source_component=c,
                       timesync_period_s=None, tlog=spec.tlogs.get(role),
                       wrap=Gate if driven else None)
             for role, c in (("vehicle", 191), ("gcs", 1))]
    out = reports.fileno()
    try:
        clock = [0.0]
        vehicle, gcs = links
        node = build_node(spec.companion, vehicle, gcs, spin_s=spec.spin_s,
                          wall=(lambda: clock[0]) if driven else time.monotonic)
        _send_json(out, {"vehicle": vehicle.local_address[1], "gcs": gcs.local_address[1]})
        serve = _serve_steps if driven else _serve_freely
        with frozen_heap():  # mavhil/heap.py, as CompanionNode.run
            served = serve(node, clock, control.fileno(), out)
        if served:
            _send_json(out, {"compute_us": list(node.stats.compute_us),
                             "answer_us": list(node.stats.answer_us),
                             "setpoints": node.stats.setpoints})
    except BaseException:
        try:
            _send_json(out, {"error": traceback.format_exc()})
        except OSError:  # the parent has gone
            pass
    finally:
        for link in links:
            link.close()


def _serve_steps(node, clock: list, control: int, out: int) -> bool:
    """Serve steps until told to stop (True) or the parent has gone (False)."""
    vehicle, gcs = node.vehicle.transport, node.gcs.transport  # Gates
    while True:
        raw = _read_exact(control, STEP.size, WAIT_S * 6)
        if raw is None:  # the parent went away (its flight failed): nothing to report
            return False
        c, n_vehicle, n_gcs = STEP.unpack(raw)
        if math.isnan(c):
            return True
        deadline = time.monotonic() + WAIT_S
        vehicle.fill(n_vehicle, deadline)
        gcs.fill(n_gcs, deadline)
        vehicle.allow(n_vehicle)
        gcs.allow(n_gcs)
        clock[0] = c
        node.service(finish=False)
        os.write(out, REPORT.pack(vehicle.written, gcs.written))
        node.finish_frame()  # nothing to send: the parent need not wait for it


def _serve_freely(node, clock: list, control: int, out: int, max_s: float = 600.0) -> bool:
    """Serve both links as they have data until told to stop (True), the parent has gone
    (False), or ``max_s`` of wall time."""
    end = time.monotonic() + max_s
    while time.monotonic() < end:
        if node.poll(1.0, also=(control,)):  # the stop record, or the end of the pipe
            return _read_exact(control, STEP.size, WAIT_S) is not None
    return True


def _send_json(fd: int, obj) -> None:
    data = json.dumps(obj).encode()
    buf = memoryview(REPORT.pack(JSON, len(data)) + data)
    while buf:  # more than a pipe holds goes out in parts, as the parent reads
        buf = buf[os.write(fd, buf):]


def _read_exact(fd: int, n: int, timeout: float) -> bytes | None:
    """n bytes from the pipe (a non-blocking descriptor: read first, and wait in ``select``
    only when nothing is there, as a lockstep step's record usually is); None at end of file;
    TimeoutError after ``timeout`` s."""
    deadline = None
    buf = b""
    while len(buf) < n:
        try:
            chunk = os.read(fd, n - len(buf))
        except BlockingIOError:
            if deadline is None:
                deadline = time.monotonic() + timeout
            remaining = deadline - time.monotonic()
            if remaining <= 0.0 or not select.select([fd], [], [], remaining)[0]:
                raise TimeoutError(f"nothing on the pipe for {timeout:g} s") from None
            continue
        if not chunk:
            return None
        buf += chunk
    return buf


class CompanionChild:
    """The parent's handle on the child. ``driven`` (lockstep): ``step()`` issues a step,
    ``report()`` waits for the next step's report; otherwise the child serves its sockets by
    itself. ``finish()`` stops it and returns its final figures; ``close()`` ends it (killed if
    it has not exited within 5 s) and is safe to call twice. Forked when this process has one
    thread (it then starts at once, with the imports already done), else spawned."""

    def __init__(self, spec: ChildSpec, error=RuntimeError, driven: bool = True):
        forkable = "fork" in multiprocessing.get_all_start_methods()  # not on Windows
        method = "fork" if forkable and threading.active_count() == 1 else "spawn"
        ctx = multiprocessing.get_context(method)
        self._error = error
        child_control, self._control = ctx.Pipe(duplex=False)
        self._reports, child_reports = ctx.Pipe(duplex=False)
        parent_ends = (self._control, self._reports) if method == "fork" else ()
        self.proc = ctx.Process(target=_child_main,
                                args=(spec, child_control, child_reports, driven, parent_ends),
                                name="mavhil-fly-companion", daemon=True)
        self.proc.start()
        child_control.close()
        child_reports.close()
        self._out, self._in = self._control.fileno(), self._reports.fileno()
        os.set_blocking(self._in, False)  # _read_exact reads first
        self.issued = 0
        self.reported = 0
        try:
            self.ports = self._json(30.0)
        except BaseException:
            self.close()
            raise

    def alive(self) -> bool:
        return self.proc.is_alive()

    def step(self, clock: float, n_vehicle: int, n_gcs: int) -> None:
        os.write(self._out, STEP.pack(clock, n_vehicle, n_gcs))
        self.issued += 1

    def report(self) -> tuple[int, int]:
        """(vehicle datagrams sent, GCS datagrams sent) after the next unreported step."""
        first, second = self._record(WAIT_S)
        if first == JSON:
            self._decode(second, WAIT_S)  # the child's error
            raise self._error("the companion process sent figures out of turn")
        self.reported += 1
        return first, second

    def finish(self) -> dict:
        while self.reported < self.issued:
            self.report()
        os.write(self._out, STEP.pack(math.nan, 0, 0))
        return self._json(WAIT_S)

    def _record(self, timeout: float) -> tuple[int, int]:
        try:
            raw = _read_exact(self._in, REPORT.size, timeout)
        except TimeoutError:
            raise self._error(f"the companion process did not answer in {timeout:g} s "
                              f"(alive: {self.proc.is_alive()})") from None
        if raw is None:
            raise self._error("the companion process stopped")
        return REPORT.unpack(raw)

    def _json(self, timeout: float) -> dict:
        first, second = self._record(timeout)
        if first != JSON:
            raise self._error("the companion process sent a step report out of turn")
        return self._decode(second, timeout)

    def _decode(self, n: int, timeout: float) -> dict:
        raw = _read_exact(self._in, n, timeout)
        out = json.loads(raw or b"{}")
        if "error" in out:
            raise self._error(f"the companion process failed:\n{out['error']}")
        return out

    def close(self) -> None:
        p = self.proc
        for pipe in (self._control, self._reports):
            pipe.close()
        p.join(5.0)
        if p.is_alive():
            p.kill()
            p.join(5.0)


# ---------------------------------------------------------------- the parent's clock


def _step_index(t: float, dt: float) -> int:
    """The physics step at which something due at ``t`` is handled: the first n with
    ``t <= n dt + 1e-9`` (sitl/endpoint.py ``advance_to``, sitl/radio.py DELIVERY_EPS_S)."""
    n = max(0, math.ceil((t - 1e-9) / dt))
    while t > n * dt + 1e-9:
        n += 1
    while n > 0 and t <= (n - 1) * dt + 1e-9:
        n -= 1
    return n


def _step_time(t: float, dt: float) -> float:
    return _step_index(t, dt) * dt


class _Group:
    """The companion's datagrams to the plant that one read point takes: those of the steps
    issued before it (up to step ``last``), entering the down channel at plant time ``t``;
    ``anchor`` the time_usec of the frame whose answer the read point waits for."""

    __slots__ = ("t", "last", "anchor")

    def __init__(self, t: float, last: int, anchor: int | None):
        self.t, self.last, self.anchor = t, last, anchor


class PipelinedServer(SitlServer):
    """A SitlServer whose lockstep clock runs the companion in a :class:`CompanionChild`,
    overlapped as the module docstring says: ``child``, ``vehicle_gate`` (the plant link's
    transport, a :class:`Gate`), ``gcs_gate`` (the ground station link's), ``companion_clock``
    (the companion's clock, a callable) and ``record_gcs(chunks, clock)`` (the ground station's
    record of what the companion sent it); :meth:`gcs_step` is the ground station's sync. The
    other keyword arguments are SitlServer's."""

    def __init__(self, endpoint, link, *, child: CompanionChild, vehicle_gate: Gate,
                 gcs_gate: Gate, companion_clock, record_gcs, **kwargs):
        super().__init__(endpoint, link, **kwargs)
        self.child, self.vehicle_gate, self.gcs_gate = child, vehicle_gate, gcs_gate
        self.companion_clock, self.record_gcs = companion_clock, record_gcs

    def _run_lockstep(self) -> None:
        ep = self.endpoint
        up, down = ep.radio.up.config, ep.radio.down.config
        self._down_latency = down.latency_s
        lossy = down.loss > 0.0 or down.corrupt > 0.0
        # the frames' deliveries can be told ahead unless the channel corrupts (then only
        # decoding the copy says whether it still carries its IMU) or has no latency
        self._tell_ahead = up.latency_s >= ep.plant.dt and up.corrupt == 0.0
        self._groups: deque[_Group] = deque()
        self._ahead: deque[tuple[float, list[bytes], int]] = deque()  # (t, packets, step)
        self._gcs_steps: deque[tuple[int, float]] = deque()  # (step, clock) unreported
        self._next_read_step = 0  # the first step a read point has not yet taken
        self._reported_vehicle = 0
        period = ep.frame_period
        k = round(ep.t / period)
        try:
            while not self._done():
                if lossy:  # RADIO_STATUS counts the down channel's losses
                    self._collect_all()
                self._frame()
                k += 1
                t_next = k * period
                if self._tell_ahead:
                    self._issue_ahead(t_next)
                while ep.t < t_next - 1e-9:
                    self._read_point(self._advance(t_next))
        finally:
            self._collect_all()

    # -- steps and read points

    def _step(self) -> int:
        self.child.step(self.companion_clock(), self.vehicle_gate.written,
                        self.gcs_gate.written)
        return self.child.issued - 1

    def gcs_step(self) -> None:
        self._gcs_steps.append((self.child.issued, self.companion_clock()))
        self._step()

    def _issue_ahead(self, t_next: float) -> None:
        """Issue now the steps for the frame deliveries due up to the next frame: no packet
        sent from then on can arrive before it, so which datagrams each read point of
        ``advance_to`` will hand the companion, and when, is already known from the up
        channel (its copies in flight, and which of them carry a new IMU). The companion
        then works on a frame while the plant flies towards its delivery."""
        ep = self.endpoint
        dt = ep.plant.dt
        end = _step_time(t_next, dt)
        due = [(_step_time(d, dt), data) for d, data in ep.radio.up.schedule()]
        due = [(s, data) for s, data in due if s <= end + 1e-12]
        anchors = ep.anchors_ahead([data for _, data in due])
        pending: list[bytes] = []
        i = 0
        while i < len(due):  # one read point per step time that delivers a new IMU
            s = due[i][0]
            anchored = False
            while i < len(due) and due[i][0] == s:
                pending.append(due[i][1])
                anchored = anchored or anchors[i] is not None
                i += 1
            if anchored:
                self._issue_for(s, pending)
                pending = []
        if pending:  # the rest go at the frame
            self._issue_for(end, pending)

    def _issue_for(self, t: float, packets: list[bytes]) -> None:
        for data in packets:
            self.link.send_bytes(data)
        self._ahead.append((t, packets, self._step()))

    def _read_point(self, deliveries: list) -> None:
        """Where the in-process plant reads its link (each return of ``advance_to``): what
        the steps before it sent enters the down channel at this plant time. Deliveries
        told ahead were sent then, and must be these."""
        t = self.endpoint.t
        ahead = self._ahead
        if ahead and abs(ahead[0][0] - t) < 1e-9:
            _, packets, last = ahead.popleft()
            if packets != [d.data for d in deliveries]:
                raise RuntimeError(f"the lookahead told other deliveries at t = {t:.6f} s")
        elif deliveries:
            if ahead:
                raise RuntimeError(f"a delivery at t = {t:.6f} s the lookahead missed")
            for d in deliveries:
                self.link.send_bytes(d.data)
            last = self._step()
        else:
            last = ahead[0][2] - 1 if ahead else self.child.issued - 1
        anchor = deliveries[-1].frame_usec if deliveries else None
        if last >= self._next_read_step:
            self._groups.append(_Group(t, last, anchor))
            self._next_read_step = last + 1
        elif anchor is not None:  # no step, no answer
            self.stats.lockstep_timeouts += 1

    # -- the plant running ahead

    def _advance(self, t_next: float) -> list:
        """``advance_to(t_next, stop_at_frame=True)``, stopping short of the time a pending
        setpoint could be due, to put it into the down channel first."""
        ep = self.endpoint
        out = []
        while True:
            limit = self._safe_until()
            if limit is not None and limit < t_next - 1e-9:
                if limit <= ep.t + 1e-9:
                    self._collect(self._groups.popleft())
                    continue
                got = ep.advance_to(limit, stop_at_frame=True)
            else:
                got = ep.advance_to(t_next, stop_at_frame=True)
            out.extend(got)
            if ep.t >= t_next - 1e-9 or any(d.frame_usec is not None for d in got):
                return out

    def _safe_until(self) -> float | None:
        """The last physics step before the first pending group could be due."""
        if not self._groups:
            return None
        dt = self.endpoint.plant.dt
        return (_step_index(self._groups[0].t + self._down_latency, dt) - 1) * dt

    # -- taking the child's output

    def _collect_all(self) -> None:
        while self._groups:
            self._collect(self._groups.popleft())

    def _collect(self, group: _Group) -> None:
        child = self.child
        while child.reported <= group.last:
            step = child.reported
            n_vehicle, n_gcs = child.report()
            self._reported_vehicle = n_vehicle
            if self._gcs_steps and self._gcs_steps[0][0] == step:
                _, clock = self._gcs_steps.popleft()
                self.record_gcs(self._take(self.gcs_gate, n_gcs), clock)
        answered = group.anchor is None
        for data in self._take(self.vehicle_gate, self._reported_vehicle):
            self.endpoint.receive(data, group.t)
            if not answered:
                answered = self._answered(self._look(data), group.anchor)
        if not answered:
            self.stats.lockstep_timeouts += 1

    @staticmethod
    def _take(gate: Gate, total: int) -> list[bytes]:
        gate.fill(total, time.monotonic() + WAIT_S)
        gate.allow(total)
        return gate.read()
