"""Per-frame statistics are bounded (mavhil/window.py): a flight of hours holds the last
WINDOW samples, not one per frame since take-off (issue 14: the plant grew 5.3 MB in 5 min)."""

from __future__ import annotations

from companion.node import NodeStats
from mavhil.window import WINDOW
from sitl.endpoint import EndpointStats
from sitl.server import ServerStats


def test_every_per_frame_figure_keeps_only_the_last_window():
    node, ep, server = NodeStats(), EndpointStats(), ServerStats()
    series = [node.compute_us, node.answer_us, ep.latencies, server.lateness]
    for k in range(3 * WINDOW):
        for s in series:
            s.append(float(k))
    for s in series:
        assert len(s) == WINDOW and s[-1] == 3 * WINDOW - 1 and s[0] == 2 * WINDOW
    assert ep.latency_summary()[2] == 3 * WINDOW - 1
