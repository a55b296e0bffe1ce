"""The pilot console (Textual): pilot input, telemetry model, widgets.

Imports only the ``mavhil`` core, never ``sitl`` or ``companion``.
"""

import mavhil  # noqa: F401  (sets MAVLINK20 before anything imports pymavlink)
