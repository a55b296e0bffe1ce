"""The PARAM protocol on the GCS link (mavlink.io, "Parameter Protocol"): PARAM_REQUEST_LIST
(the whole list at once, again :data:`PARAMS_PER_BEAT` a heartbeat until done),
PARAM_REQUEST_READ by name or index, PARAM_SET.

Every parameter is declared REAL32 (companion/params.py) and travels so in PARAM_VALUE. A
PARAM_SET is answered, as the protocol asks whether it was taken or not, by a PARAM_VALUE
carrying the value in force; it is refused, and nothing changes, when its ``param_type`` is
not the parameter's declared type (an INT32 set of a REAL32 parameter: its float field would
hold the bits of an integer — PX4 refuses it likewise), or its value is not finite or outside
the parameter's range. A refusal is counted (``stats.refused_gcs``) and said in a STATUSTEXT,
rate-limited by reason (mavhil/refusals.py: the first at once, the rest summed into one a
second). A PARAM_SET of a name that does not exist gets no PARAM_VALUE (there is none to
give), only the STATUSTEXT.

The values taken are saved to the node's parameter file (companion/param_file.py) once per
pass of the node's loop, however many came in it. A save that fails (an unwritable path) never
stops the flight: the values stay in force in memory, a log line says why when saving starts
to fail (and another when it works again), and a STATUSTEXT, rate-limited, after each PARAM_SET
whose value could not be saved.
"""

from __future__ import annotations

import logging

from companion.params import ParamError
from mavhil import wire
from mavhil.refusals import Refusals

__all__ = ["Parameters", "PARAMS_PER_BEAT", "NOT_SAVED"]

M = wire.M
REAL32 = M.MAV_PARAM_TYPE_REAL32
PARAMS_PER_BEAT = 20  # PARAM_VALUE per heartbeat while a parameter list goes out
NOT_SAVED = "Params in memory only: file not saved"
log = logging.getLogger(__name__)

_TYPE_NAMES = {getattr(M, n): n[len("MAV_PARAM_TYPE_"):] for n in dir(M)
               if n.startswith("MAV_PARAM_TYPE_") and isinstance(getattr(M, n), int)}


def _param_id(msg) -> str:
    """The message's parameter name ("" for one that is not text)."""
    name = msg.param_id
    return name.rstrip("\0") if isinstance(name, str) else ""


class Parameters:
    """The parameter protocol of a GCS link (``side``: its GcsSide)."""

    def __init__(self, side):
        self.side, self.node = side, side.node
        self._cursor: int | None = None
        self.refusals = Refusals()  # PARAM_SETs refused, and saves failed, by reason
        self._unsaved = False  # a value taken since the last save
        self._save_failing = False

    def handle(self, msg) -> None:
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            self._cursor = 0
            self.send_chunk(all_now=True)
        elif kind == "PARAM_REQUEST_READ":
            self._read(msg)
        elif kind == "PARAM_SET":
            self._set(msg)

    def _read(self, msg) -> None:
        params = self.node.params
        name = _param_id(msg)
        names = params.names()
        if name in params.params:
            self._value(name)
        elif 0 <= msg.param_index < len(names):
            self._value(names[msg.param_index])

    def _set(self, msg) -> None:
        params = self.node.params
        name = _param_id(msg)
        p = params.params.get(name)
        if p is None:
            self._refuse("PARAM_SET: no such parameter")
            return
        if msg.param_type != p.type:
            got = _TYPE_NAMES.get(msg.param_type, str(msg.param_type))
            self._refuse(f"PARAM_SET {name}: {got}, not {_TYPE_NAMES[p.type]}")
        else:
            try:
                params.set(name, msg.param_value)
            except ParamError as exc:
                self._refuse(f"PARAM_SET {name}: {exc.problem}")
            else:
                self._unsaved = True
        self._value(name)  # the echo carries the value in force

    def _refuse(self, reason: str) -> None:
        self.node.stats.refused_gcs += 1
        self._say(reason)

    def _say(self, reason: str) -> None:
        text = self.refusals.refuse(reason, self.node.wall())
        if text is not None:
            more = text[len(reason):]  # " (N more)": kept whole within STATUSTEXT's 50
            self.side.text(4, reason[:50 - len(more)] + more)

    def save(self) -> None:
        """Save the values taken since the last save, if there is a file (the module
        docstring): once per pass of the node's loop."""
        file = self.node.param_file
        if not self._unsaved or file is None:
            return
        self._unsaved = False
        problem = file.save(self.node.params)
        if problem is None:
            if self._save_failing:
                log.warning("companion: parameters saved again to %s", file.path)
            self._save_failing = False
            return
        if not self._save_failing:
            log.warning("companion: parameters not saved, in force in memory only: %s", problem)
        self._save_failing = True
        self._say(NOT_SAVED)

    def _value(self, name: str) -> None:
        params = self.node.params
        names = params.names()
        link = self.side.link
        link.send(link.mav.param_value_encode(
            name.encode(), params.get(name), params.params[name].type, len(names),
            names.index(name)))

    def send_chunk(self, all_now: bool = False) -> None:
        """The next PARAMS_PER_BEAT parameters of a list being sent (all with ``all_now``)."""
        if self._cursor is None:
            return
        names = self.node.params.names()
        end = len(names) if all_now else min(len(names), self._cursor + PARAMS_PER_BEAT)
        for name in names[self._cursor:end]:
            self._value(name)
        self._cursor = None if end >= len(names) else end
