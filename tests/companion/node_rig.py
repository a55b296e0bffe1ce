"""Test rigs for the companion: the flight stack in a closed loop with the plant (no I/O), and
the whole CompanionNode between an in-process plant endpoint and a pymavlink ground station.

Closed loop (:func:`fly_stack`): ``sitl.plant.Plant`` with a ``SensorSuite`` (noise on, seeded),
one ``SensorFrame`` per 20 ms, ``FlightStack.step`` on it, and the commands applied to the
plant 40 ms (two frames) after the sample they answer — the 50 Hz link with 20 ms each way.

Node rig (:class:`NodeRig`): the plant's ``PlantEndpoint`` (radio 20 ms each way) stepped in
lockstep by the test; its frames go over real UDP on 127.0.0.1 ephemeral ports to the node's
vehicle link, the node's setpoints come back the same way; a pymavlink ``mavutil`` client plays
the ground station on the node's GCS link (a udpin link serving many, as ``mavhil companion``'s;
``second_gcs`` adds another ground station on it, or on a link of its own in a `LinkGroup`). The node's wall clock is the plant clock, so the
failsafe timers count plant time and every run is deterministic and needs no sleeps. Every loop
is bounded; ``close()`` closes every socket.
"""

from __future__ import annotations

import math
import select
from dataclasses import replace

import numpy as np

import mavhil  # noqa: F401  (MAVLINK20=1 before pymavlink)
from pymavlink import mavutil

from companion import registry
from companion.flight import FlightConfig, FlightStack, PilotCommand
from companion.modes import Mode, ModeConfig, Supervisor
from companion.node import CompanionNode
from mavhil.airframe import load_airframe
from testbed.direct import LoopLog, fly_direct
from mavhil.link import Codec, LinkGroup, open_link
from sitl.endpoint import EndpointConfig, PlantEndpoint
from sitl.plant import InitialState, Plant
from sitl.radio import ChannelConfig, Radio
from sitl.sensors.config import SensorConfig
from sitl.sensors.suite import SensorSuite

AIRFRAME = "quad-1250"
FRAME_DT = 0.02


def tilt_deg(q) -> float:
    """Angle between body z and world z (deg): arccos(1 − 2(q1² + q2²))."""
    c = 1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2])
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


# ---------------------------------------------------------------- in-process closed loop


def make_plant(seed: int = 1, initial: InitialState | None = None, motor_gains=None,
               sensors: SensorConfig | None = None):
    af = load_airframe(AIRFRAME)
    cfg = sensors or SensorConfig()
    suite = SensorSuite(af, cfg, np.random.default_rng(seed))
    return af, cfg, Plant(af, sensors=suite, initial=initial, motor_gains=motor_gains)


def fly_stack(controller: str, modes, seconds: float, *, pilot=PilotCommand(),
              initial: InitialState | None = None, seed: int = 1,
              estimator: str = "complementary", delay_frames: int = 2,
              config: FlightConfig | None = None, motor_gains=None, law=None,
              on_frame=None) -> tuple[FlightStack, LoopLog]:
    """Fly ``FlightStack`` around the plant; ``modes(k)`` (or a Mode) per frame k, ``pilot``
    a PilotCommand or ``pilot(k)``; ``controller`` and ``estimator`` registry names (or
    ``law`` the attitude law itself), ``config`` the stack's FlightConfig, ``motor_gains`` the
    plant's a_i, ``on_frame(k, stack, plant)`` runs before frame k."""
    af, cfg, plant = make_plant(seed, initial, motor_gains)
    stack = make_stack(af, controller, estimator, cfg, config, law)
    stack.latency = delay_frames * FRAME_DT
    log = fly_direct(plant, stack, int(round(seconds / FRAME_DT)), modes=modes, pilot=pilot,
                     delay_frames=delay_frames, frame_dt=FRAME_DT, on_frame=on_frame)
    return stack, log


def make_stack(af, controller: str, estimator: str, sensors: SensorConfig,
               config: FlightConfig | None = None, law=None) -> FlightStack:
    """The FlightStack the registry builds for these names, heading on the plant's field."""
    law = law or registry.make_controller(controller, af)
    est = registry.make_estimator(estimator, af, sensors.mag.earth_field())
    return FlightStack(af, config or FlightConfig(), law, est)


# ---------------------------------------------------------------- the node over UDP


class NodeRig:
    """Plant endpoint ⇄ UDP ⇄ CompanionNode ⇄ UDP ⇄ pymavlink GCS, stepped by the test."""

    def __init__(self, controller: str = "quaternion", *, output: str = "motors",
                 params_path: str | None = None, modes: ModeConfig | None = None,
                 initial: InitialState | None = None, seed: int = 3,
                 latency_s: float = 0.02, estimator: str = "complementary",
                 report_latency: bool = True, second_gcs: str | None = None,
                 sensors: SensorConfig | None = None):
        """``second_gcs``: None; "port", a second ground station (``gcs2``, a mavutil client
        that only beats, as QGC does) on the node's GCS port; "link", the same on a GCS link
        of its own, the node's GCS side a LinkGroup of the two. ``sensors``: the plant's
        (default SensorConfig())."""
        self._closers = []
        try:
            self._open(controller, output, params_path, modes, initial, seed, latency_s,
                       estimator, report_latency, second_gcs, sensors)
        except BaseException:
            self.close()
            raise

    def _open(self, controller, output, params_path, modes, initial, seed, latency_s,
              estimator, report_latency, second_gcs, sensors):
        af, cfg, self.plant = make_plant(seed, initial, sensors=sensors)
        rng = np.random.default_rng(seed + 100)
        radio = Radio(ChannelConfig(latency_s=latency_s), ChannelConfig(latency_s=latency_s), rng)
        self.ep = PlantEndpoint(self.plant, radio, Codec(1, 1),
                                EndpointConfig(report_latency=report_latency))
        self.vehicle = self._keep(open_link("udpin:127.0.0.1:0", source_system=1,
                                            source_component=191, timesync_period_s=None))
        self.node_gcs = self._keep(open_link("udpin:127.0.0.1:0", source_system=1,
                                             source_component=1, timesync_period_s=None,
                                             peers="many"))
        vport = self.vehicle.local_address[1]
        gport = self.node_gcs.local_address[1]
        node_gcs = self.node_gcs
        self.gcs2 = None
        self.gcs2_msgs: list = []  # every message the second GCS received
        if second_gcs is not None:
            port2 = gport
            if second_gcs == "link":
                own = self._keep(open_link("udpin:127.0.0.1:0", source_system=1,
                                           source_component=1, timesync_period_s=None,
                                           peers="many"))
                node_gcs = LinkGroup([self.node_gcs, own])
                port2 = own.local_address[1]
            self.gcs2 = self._keep(mavutil.mavlink_connection(
                f"udpout:127.0.0.1:{port2}", source_system=255, source_component=191,
                dialect="development"))
        self.plant_link = self._keep(open_link(f"udpout:127.0.0.1:{vport}", source_system=1,
                                               source_component=1, timesync_period_s=None))
        self.gcs = self._keep(mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{gport}", source_system=255, source_component=190,
            dialect="development"))
        self._peek = Codec(0, 0)
        self._radio_latency, self._report_latency = latency_s, report_latency
        self.wall = 0.0
        self._wall_base = 0.0  # the companion's wall clock at the plant's time 0
        stack = make_stack(af, controller, estimator, cfg)
        self.node = CompanionNode(self.vehicle, node_gcs, stack,
                                  Supervisor(modes or ModeConfig()), output=output,
                                  params_path=params_path, wall=lambda: self.wall)
        self.setpoints: list = []  # (plant time received, message) of every setpoint
        self.gcs_msgs: list = []  # every message the GCS received
        self.pilot = (0, 0, 0, 0)  # MANUAL_CONTROL x, y, z, r sent every frame
        self.sticks = True  # False: a ground station without sticks (heartbeats only)
        self.gcs_alive = True
        self.vehicle_alive = True

    def _keep(self, closable):
        self._closers.append(closable)
        return closable

    def close(self) -> None:
        for c in reversed(self._closers):
            try:
                c.close()
            except Exception:
                pass
        self._closers.clear()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------ stepping

    def frame(self) -> None:
        """One 20 ms frame: the GCS talks (if alive), the plant samples and runs, the node
        answers each IMU frame, the answer enters the plant's down channel."""
        if self.gcs_alive:
            self.gcs.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS,
                                        mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            if self.sticks:
                self.gcs.mav.manual_control_send(1, *self.pilot, 0)
        if self.gcs2 is not None:
            self.gcs2.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS,
                                         mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        ep = self.ep
        if self.vehicle_alive:
            ep.frame()
        t_next = ep.t + ep.frame_period
        while ep.t < t_next - 1e-9:
            deliveries = ep.advance_to(t_next, stop_at_frame=True)
            self.wall = self._wall_base + ep.t
            if not self.vehicle_alive:
                continue
            for d in deliveries:
                self.plant_link.send_bytes(d.data)
            if any(d.frame_usec is not None for d in deliveries):
                self._node_answers()
        self.wall = self._wall_base + ep.t
        self.node.poll(0.0)  # housekeeping at the frame's end (heartbeats, failsafe timers)
        self.drain_gcs()

    def restart_plant(self, seed: int = 7, initial: InitialState | None = None) -> None:
        """A new plant process, as after ``kill -9`` and a restart: its clock starts at 0 (the
        companion's goes on), on the ground, its radio empty; the same socket (the test is
        about the vehicle's clock and state, not the peer's address)."""
        self._wall_base = self.wall
        _, _, self.plant = make_plant(seed, initial)
        rng = np.random.default_rng(seed + 100)
        lat = self._radio_latency
        radio = Radio(ChannelConfig(latency_s=lat), ChannelConfig(latency_s=lat), rng)
        self.ep = PlantEndpoint(self.plant, radio, Codec(1, 1),
                                EndpointConfig(report_latency=self._report_latency))

    def inject(self, msg) -> None:
        """One message onto the vehicle link, as the plant would send it (its ids, its peer)."""
        self.plant_link.send_bytes(self.plant_link.codec.encode(msg))
        self._node_reads()

    def _node_reads(self) -> None:
        for _ in range(5):
            self.node.poll(0.02)

    def frames(self, n: int) -> None:
        for _ in range(n):
            self.frame()

    def _node_answers(self) -> None:
        node = self.node
        def taken():  # flown, dropped as stale, or refused
            return node.stats.frames + node.stats.stale_frames + node.refused.total

        before = taken()
        for _ in range(50):  # bounded: loopback datagrams are there within a poll or two
            node.poll(0.1)
            if taken() > before:
                break
        else:
            raise AssertionError("the node did not take the sensor frame")
        if node.supervisor.vehicle_failsafe:
            return
        self._read_setpoints(wait=0.5)

    def _read_setpoints(self, wait: float) -> int:
        tr = self.plant_link.transport
        got = 0
        chunks = tr.read()
        if not chunks and wait > 0:
            ready, _, _ = select.select([tr.fileno()], [], [], wait)
            if ready:
                chunks = tr.read()
        for data in chunks:
            self.ep.receive(data, self.ep.t)
            for msg in self._peek.decode(data):
                if msg.get_type() in ("HIL_ACTUATOR_CONTROLS", "SET_ATTITUDE_TARGET"):
                    self.setpoints.append((self.ep.t, msg))
                    got += 1
        return got

    def poll_node(self, rounds: int = 5) -> None:
        """Let the node read the GCS without a new sensor frame (bounded)."""
        for _ in range(rounds):
            self.node.poll(0.02)
        self._read_setpoints(wait=0.0)
        self.drain_gcs()

    def drain_gcs(self) -> list:
        """What the ground station received since the last call (the second one's goes to
        ``gcs2_msgs``)."""
        if self.gcs2 is not None:
            self.gcs2_msgs.extend(self._drain(self.gcs2))
        new = self._drain(self.gcs)
        self.gcs_msgs.extend(new)
        return new

    @staticmethod
    def _drain(gcs) -> list:
        new = []
        for _ in range(10000):
            m = gcs.recv_match(blocking=False)
            if m is None:
                break
            if m.get_type() != "BAD_DATA":
                new.append(m)
        return new

    # ------------------------------------------------------------ GCS helpers

    def command(self, cmd: int, *params: float, wait_frames: int = 0, second: bool = False):
        """COMMAND_LONG from the GCS (``second``: from the second one); returns the
        COMMAND_ACK it received for it (None if none came)."""
        p = list(params) + [0.0] * (7 - len(params))
        gcs, msgs = (self.gcs2, self.gcs2_msgs) if second else (self.gcs, self.gcs_msgs)
        mark = len(msgs)
        gcs.mav.command_long_send(1, 1, cmd, 0, *p)
        for _ in range(max(1, wait_frames) if wait_frames else 1):
            if wait_frames:
                self.frame()
            else:
                self.poll_node()
            ack = self.ack_since(mark, cmd, msgs)
            if ack is not None:
                return ack
        return self.ack_since(mark, cmd, msgs)

    def ack_since(self, mark: int, cmd: int, msgs: list | None = None):
        for m in (self.gcs_msgs if msgs is None else msgs)[mark:]:
            if m.get_type() == "COMMAND_ACK" and m.command == cmd:
                return m
        return None

    def texts(self, since: int = 0) -> list[str]:
        return [m.text for m in self.gcs_msgs[since:] if m.get_type() == "STATUSTEXT"]

    def heartbeats(self, since: int = 0) -> list:
        return [m for m in self.gcs_msgs[since:] if m.get_type() == "HEARTBEAT"]

    def frames_until(self, predicate, max_frames: int) -> int:
        """Run frames until ``predicate()``; the number run (AssertionError if never)."""
        for k in range(max_frames):
            if predicate():
                return k
            self.frame()
        if predicate():
            return max_frames
        raise AssertionError(f"condition not met within {max_frames} frames")

    def altitude(self) -> float:
        return -self.plant.truth().p_w[2]

    def converge(self, max_frames: int = 200) -> int:
        return self.frames_until(lambda: self.node.last_output is not None and
                                 self.node.last_output.estimate.health.converged, max_frames)

    def take_off(self, altitude: float = 2.0, max_frames: int = 400) -> None:
        self.converge()
        ack = self.command(mavutil.mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, altitude)
        assert ack is not None and ack.result == mavutil.mavlink.MAV_RESULT_ACCEPTED, \
            self.texts()
        self.pilot = (0, 0, 500, 0)  # stick centred: hold altitude once TAKEOFF hands over
        self.frames_until(lambda: self.altitude() > 0.9 * altitude, max_frames)


__all__ = ["NodeRig", "fly_stack", "make_plant", "tilt_deg", "LoopLog", "Mode", "PilotCommand",
           "InitialState", "ModeConfig"]
