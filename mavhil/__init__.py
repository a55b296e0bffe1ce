"""mavhil: a MAVLink hardware-in-the-loop stack for multirotors — the shared core.

The core modules (geometry, airframe, errors, link, wire, the MAVLink contract, config) import
no other project package; sitl, companion and gcs import only the core; the ``testbed``
package (the command line, ``mavhil up``, scripted flights, sweeps) sits on top.
"""

import os

# pymavlink picks its dialect and wire version at import time: MAVLink 2 everywhere.
os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "development")  # mavhil/dialect.py

__version__ = "0.1.0"
