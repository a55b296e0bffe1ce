"""The shared MAVLink 2 link layer: addresses, links, a socket-free codec, statistics, TIMESYNC,
signing and tlog recording, on top of pymavlink's generated ``development`` dialect (``common``
and the messages being standardised: mavhil/dialect.py).

Typical use::

    from mavhil.link import open_link
    with open_link("udpin:127.0.0.1:14540", source_system=1, source_component=191) as link:
        link.mav.heartbeat_send(mavlink2.MAV_TYPE_ONBOARD_CONTROLLER, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        for msg in link.recv(timeout=0.02):
            ...

A ``udpin`` link serves the peers its policy names (``open_link(..., peers="one" | "many",
peer_timeout_s=...)``, `mavhil.link.peers`); a `LinkGroup` puts several links behind one
front (a program with ground stations on different transports).

``mavlink2`` is pymavlink's ``dialects.v20.development`` module (message classes and enums).
"""

from mavhil.link.address import LinkAddress, parse_address
from mavhil.link.codec import Codec, mavlink2
from mavhil.link.connection import Link, open_link
from mavhil.link.group import LinkGroup
from mavhil.link.peers import PEER_POLICIES, PEER_TIMEOUT_S, Peers
from mavhil.link.rejections import Rejections
from mavhil.link.signing import (DEFAULT_ALLOW_UNSIGNED, Signing, default_key_path,
                                 key_from_passphrase, load_key_file, user_key,
                                 verify_signature)
from mavhil.link.stats import LinkStats, RateMeter, SenderStats
from mavhil.link.timesync import Timesync, TimesyncEstimator
from mavhil.link.tlog import TlogWriter

__all__ = [
    "LinkAddress", "parse_address", "Codec", "mavlink2", "Link", "open_link", "LinkGroup",
    "Peers", "PEER_POLICIES", "PEER_TIMEOUT_S", "Rejections", "Signing",
    "key_from_passphrase", "load_key_file", "default_key_path", "user_key",
    "verify_signature", "DEFAULT_ALLOW_UNSIGNED",
    "LinkStats", "RateMeter", "SenderStats", "Timesync", "TimesyncEstimator", "TlogWriter",
]
