"""MAVLink 2 message signing: keys, configuration, and the receiver's checks.

Spec (mavlink.io, "Message Signing"): a signed packet ends with a 13-byte block
``link_id (1) | timestamp (6, little-endian, units of 10 µs since 2015-01-01 00:00 UTC) |
signature (6)``, where ``signature = SHA-256(secret_key ‖ header ‖ payload ‖ crc ‖ link_id ‖
timestamp)[:6]``. A receiver accepts a packet when the signature matches and the timestamp is
newer than the last one accepted on the same stream (link_id, sysid, compid); a new stream is
accepted if its timestamp is at most one minute behind the receiver's own.

pymavlink's receive path has two flaws (dialects/v20/common.py, ``MAVLink.check_signature`` and
``MAVLink.decode``): it stores the packet's timestamp in ``signing.stream_timestamps`` *before*
comparing the signature, so one forged packet with a far-future timestamp makes every later
genuine packet "old" (the real peer is locked out); and when a signature fails it still asks
``allow_unsigned_callback``, so an allow-listed id with a bad signature is admitted. `Codec`
therefore never gives pymavlink the key for parsing: it verifies each packet itself with
`verify_signature` (the same hash pymavlink uses), records the stream timestamp only after the
signature matched, and consults the allow-list only for packets that carry no signature at all.
Sending uses pymavlink's own signing (``MAVLink.signing``).

**Timestamps from the future.** The spec also says a receiver should replace its own timestamp
with a correctly signed packet's when that is greater (for devices without a clock, so that
their packets are not refused as a stale stream). With that rule one signed packet stamped ten
years ahead — from a peer with a broken clock, or anyone holding the key — moves the receiver's
timestamp ten years ahead: every new stream, the real peer's on a fresh link id too, is then
"more than a minute behind" and refused, and had it used the real peer's stream, that stream's
genuine packets are all "old". Every mavhil program runs on a computer with a clock, so here:

- a signed packet whose timestamp is more than ``Signing.future_slack_s`` (60 s, the spec's
  one-minute tolerance mirrored) ahead of our own wall clock is refused (``future`` in the
  link statistics) and changes nothing: neither its stream's timestamp nor ours;
- our own timestamp is never taken from a packet: it is our wall clock, at least one more than
  the last we sent (pymavlink's ``MAVLink.signing.timestamp`` is bumped only by our sends);
- a new stream is judged against the same wall clock, so a restarted peer, or one on a fresh
  link id, is accepted at once.

A peer whose clock is more than a minute ahead of ours is therefore refused until the clocks
agree (NTP); ``future_slack_s`` widens the tolerance.

**Unsigned packets** on a signed link are refused and counted by message type (the spec's
"all other packets will be rejected if not signed"), except the ids of
``Signing.allow_unsigned``: by default RADIO_STATUS alone, which SiK radios inject unsigned (the
spec's example; ArduPilot's list). PX4 (v1.18) also admits HEARTBEAT, ADSB_VEHICLE and
COLLISION for discovery and traffic; mavhil does not admit HEARTBEAT, because a ground
station's heartbeat is what holds off the companion's GCS-loss failsafe, and a vehicle's is
what the console shows as armed or not: an unsigned one admitted would let anyone do both.
ArduPilot accepts everything unsigned on its USB port (a "secure channel"); mavhil's links are
UDP sockets any local process can send to, so none is treated so.

MAVLink 1 frames (start marker 0xFE) are refused on every link, signed or not (`Codec`): they
cannot be signed, and mavhil speaks MAVLink 2 only.
"""

from __future__ import annotations

import hashlib
import math
import os
import stat
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping

from mavhil.dialect import mavlink2
from mavhil.errors import ConfigError

__all__ = ["Signing", "key_from_passphrase", "load_key_file", "default_key_path", "user_key",
           "verify_signature",
           "signature_timestamp", "signing_timestamp_now", "SIGNING_EPOCH_UNIX",
           "DEFAULT_ALLOW_UNSIGNED", "FUTURE_SLACK_S"]

SIGNING_EPOCH_UNIX = 1420070400          # 2015-01-01 00:00:00 UTC
DEFAULT_ALLOW_UNSIGNED = frozenset({mavlink2.MAVLINK_MSG_ID_RADIO_STATUS})
_SIG_LEN = mavlink2.MAVLINK_SIGNATURE_BLOCK_LEN   # 13
#: s, how far ahead of our wall clock a signed packet's timestamp may be (module docstring)
FUTURE_SLACK_S = 60.0


def key_from_passphrase(passphrase: str) -> bytes:
    """32-byte key = SHA-256(passphrase, UTF-8), as MAVProxy's ``signing setup`` does."""
    if not passphrase:
        raise ValueError("empty signing passphrase")
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def load_key_file(path: str | os.PathLike, *, create: bool = True) -> bytes:
    """Read a 32-byte key from `path` (64 hex digits, or 32 raw bytes).

    If the file is missing and `create`, a new random key (os.urandom, a cryptographic source —
    not the simulation's seeded generator) is written as hex with mode 0600 (if another
    process creates it first, its key is read). Raises ConfigError naming the file if it
    holds something else, is a directory or cannot be read or created. Warns if the file is
    readable by others.
    """
    path = os.fspath(path)
    try:
        return _read_key(path)
    except FileNotFoundError:
        if not create:
            raise ConfigError(path, "signing key", "file not found") from None
    key = os.urandom(32)
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:  # another program created it between our look and our create
        return load_key_file(path, create=False)
    except FileNotFoundError:
        raise ConfigError(path, "signing key", f"cannot create it: folder "
                                               f"{os.path.dirname(path) or '.'} does not exist"
                          ) from None
    except OSError as exc:
        raise ConfigError(path, "signing key", f"cannot create it: "
                                               f"{(exc.strerror or str(exc)).lower()}") from None
    try:
        os.fchmod(fd, 0o600)
        os.write(fd, key.hex().encode("ascii") + b"\n")
    finally:
        os.close(fd)
    return key


def _read_key(path: str) -> bytes:
    """The key in the file `path`; FileNotFoundError if there is none (load_key_file)."""
    try:
        with open(path, "rb") as f:
            data = f.read(1024)
            mode = os.fstat(f.fileno()).st_mode
    except FileNotFoundError:
        raise
    except IsADirectoryError:
        raise ConfigError(path, "signing key", "is a directory, not a file") from None
    except OSError as exc:  # no permission, an unreadable device
        raise ConfigError(path, "signing key", (exc.strerror or str(exc)).lower()) from None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        warnings.warn(f"{path}: signing key file is accessible by group/others "
                      f"(mode {stat.S_IMODE(mode):o}); chmod 600 it", stacklevel=3)
    text = data.strip()
    if len(text) == 64:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    if len(data) == 32:
        return bytes(data)
    raise ConfigError(path, "signing key", "expected 64 hex digits or 32 raw bytes")


def default_key_path(environ: Mapping[str, str] = os.environ) -> Path:
    """Where `mavhil up` keeps its key: ``$XDG_CONFIG_HOME/mavhil/signing.key``, or
    ``~/.config/mavhil/signing.key`` when XDG_CONFIG_HOME is unset, empty or relative (the XDG
    Base Directory specification: relative paths are ignored)."""
    base = environ.get("XDG_CONFIG_HOME", "")
    if not os.path.isabs(base):
        home = environ.get("HOME") or os.path.expanduser("~")
        base = os.path.join(home, ".config")
    return Path(base) / "mavhil" / "signing.key"


def user_key(path: str | os.PathLike | None = None) -> tuple[Path, bytes]:
    """The key file `path` (None: `default_key_path`) and its key, created on first use: the
    default folder with mode 0700, the file with 0600 (`load_key_file`). ConfigError naming
    the file (or folder) when it cannot be read or made."""
    if path is not None:
        return Path(path), load_key_file(path)
    path = default_key_path()
    folder = path.parent
    if not folder.is_dir():
        try:
            folder.mkdir(mode=0o700, parents=True, exist_ok=True)
            os.chmod(folder, 0o700)  # whatever the umask
        except OSError as e:
            raise ConfigError(str(folder), "signing key folder",
                              f"cannot create: {e.strerror}") from None
    return path, load_key_file(path)


def signing_timestamp_now(wall_clock: Callable[[], float] = time.time) -> int:
    """The signing timestamp for now: 10 µs units since 2015-01-01 00:00 UTC."""
    return int((wall_clock() - SIGNING_EPOCH_UNIX) * 100_000)


def signature_timestamp(msgbuf) -> int:
    """The 48-bit timestamp of a signed packet (whole packet bytes)."""
    return int.from_bytes(msgbuf[-12:-6], "little")


def verify_signature(key: bytes, msgbuf) -> bool:
    """True if the signed packet `msgbuf` (whole packet, signature block included) carries the
    signature SHA-256(key ‖ packet without the 6 signature bytes)[:6] — the spec's, and the hash
    pymavlink's ``check_signature`` computes."""
    if len(msgbuf) < _SIG_LEN + 12:
        return False
    h = hashlib.sha256(key)
    h.update(msgbuf[:-6])
    return h.digest()[:6] == bytes(msgbuf[-6:])


@dataclass
class Signing:
    """Signing configuration of one link end.

    key: the 32-byte secret. link_id: our outgoing link id (0..255). allow_unsigned: message ids
    admitted *without* a signature (never with a bad one); default RADIO_STATUS, which SiK radios
    inject unsigned. sign_outgoing: sign what we send. wall_clock: seconds since the Unix epoch,
    for our outgoing timestamps and the receiver's checks (tests pass a fake). future_slack_s:
    how far ahead of that clock an incoming timestamp may be, s (module docstring).
    """

    key: bytes
    link_id: int = 0
    allow_unsigned: frozenset[int] = DEFAULT_ALLOW_UNSIGNED
    sign_outgoing: bool = True
    wall_clock: Callable[[], float] = field(default=time.time, repr=False)
    future_slack_s: float = FUTURE_SLACK_S

    def __post_init__(self):
        if not isinstance(self.key, (bytes, bytearray)) or len(self.key) != 32:
            raise ValueError("signing key must be 32 bytes")
        self.key = bytes(self.key)
        if not 0 <= self.link_id <= 255:
            raise ValueError("link_id must be in 0..255")
        self.allow_unsigned = frozenset(int(i) for i in self.allow_unsigned)
        if not 0.0 < self.future_slack_s < math.inf:
            raise ValueError(f"future_slack_s must be > 0 s and finite, "
                             f"got {self.future_slack_s!r}")

    @classmethod
    def from_passphrase(cls, passphrase: str, **kw) -> "Signing":
        """Key = SHA-256(passphrase)."""
        return cls(key=key_from_passphrase(passphrase), **kw)

    @classmethod
    def from_key_file(cls, path: str | os.PathLike, *, create: bool = True, **kw) -> "Signing":
        """Key read from (or, if missing, created in) `path`; see `load_key_file`."""
        return cls(key=load_key_file(path, create=create), **kw)
