"""What the ground stations are told about the radio and the loops' targets, beside the streams
(companion/ground/streams.py).

- **RADIO_STATUS**: each one the vehicle sends (its radio's RSSI, noise, errors, buffer) is
  passed on to every GCS link, re-encoded from this node, as a ground radio passes its own;
  right after it, NAMED_VALUE_FLOAT :data:`~mavhil.contract.RADIO_LOSS`: the vehicle link's
  packet loss since the previous RADIO_STATUS, % of the packets the vehicle sent
  (``Δlost / (Δlost + Δreceived)`` from the link's sequence accounting, every sender summed).
  A ground station sees the radio the vehicle flies over, not only its own link.
- **POSITION_TARGET_LOCAL_NED** at 5 Hz (frames ``k % 10 == 7``, between the streams' 10 Hz
  frames): the altitude the stack holds (``z = −altitude_target``, NED) with every other field
  ignored by its type_mask; not sent while the stack holds none (ATTITUDE: the pilot's thrust).
"""

from __future__ import annotations

from mavhil import wire
from mavhil.contract import RADIO_LOSS

__all__ = ["Relay", "Z_ONLY"]

M = wire.M
#: POSITION_TARGET_LOCAL_NED type_mask: every field ignored but z
Z_ONLY = (M.POSITION_TARGET_TYPEMASK_X_IGNORE | M.POSITION_TARGET_TYPEMASK_Y_IGNORE
          | M.POSITION_TARGET_TYPEMASK_VX_IGNORE | M.POSITION_TARGET_TYPEMASK_VY_IGNORE
          | M.POSITION_TARGET_TYPEMASK_VZ_IGNORE | M.POSITION_TARGET_TYPEMASK_AX_IGNORE
          | M.POSITION_TARGET_TYPEMASK_AY_IGNORE | M.POSITION_TARGET_TYPEMASK_AZ_IGNORE
          | M.POSITION_TARGET_TYPEMASK_YAW_IGNORE | M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)


class Relay:
    """The radio's figures and the altitude target for a GCS link (``side``: its GcsSide)."""

    def __init__(self, side):
        self.side = side
        self._mark: tuple[int, int] | None = None  # (lost, received) at the last RADIO_STATUS

    def radio(self, msg, stats, time_boot_ms: int) -> None:
        """Pass on a vehicle RADIO_STATUS, then the vehicle link's loss since the last one."""
        lost = sum(s.lost for s in stats.senders.values())
        received = sum(s.received for s in stats.senders.values())
        mark, self._mark = self._mark, (lost, received)
        link = self.side.link
        mav = link.mav
        out = [mav.radio_status_encode(msg.rssi, msg.remrssi, msg.txbuf, msg.noise,
                                       msg.remnoise, msg.rxerrors, msg.fixed)]
        if mark is not None:
            d_lost, d_rx = lost - mark[0], received - mark[1]
            pct = 100.0 * d_lost / (d_lost + d_rx) if d_lost + d_rx > 0 else 0.0
            out.append(mav.named_value_float_encode(time_boot_ms, RADIO_LOSS.encode(), pct))
        link.send_many(out)

    def targets(self, k: int, stack, t: float) -> None:
        """Frame ``k``'s POSITION_TARGET_LOCAL_NED (module docstring); ``t`` the frame's s."""
        if k % 10 != 7:
            return
        alt = getattr(stack, "altitude_target", None)
        if alt is None:
            return
        link = self.side.link
        link.send(link.mav.position_target_local_ned_encode(
            wire.msec(t), M.MAV_FRAME_LOCAL_NED, Z_ONLY, 0.0, 0.0, -alt, 0.0, 0.0, 0.0,
            0.0, 0.0, 0.0, 0.0, 0.0))
