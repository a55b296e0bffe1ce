"""The live plots' braille raster: every point in the window lands on its dot, consecutive
points in one pixel column are joined, a cell takes the first series' colour, and values outside
the range are clamped to its edge. Checked against a plain point-by-point drawing."""

from __future__ import annotations

import math
import random
from collections import deque

from gcs.widgets import braille_plot

DOTS = ((0x01, 0x08), (0x02, 0x10), (0x04, 0x20), (0x40, 0x80))  # Unicode braille, 2 × 4


def reference(series, t_end, window_s, width, height, lo, hi, scale):
    """Each point's dot, and a vertical run to the previous point when both are in one
    column: (bits, colour) per cell, row by row."""
    bits = [[0] * width for _ in range(height)]
    colour = [[None] * width for _ in range(height)]
    t0 = t_end - window_s
    sx = (2 * width - 1) / window_s
    sy = (4 * height - 1) / (hi - lo)
    for points, style in series:
        prev = None
        for t, v in points:
            if t < t0:
                continue
            px = int((t - t0) * sx)
            py = int((hi - min(max(v * scale, lo), hi)) * sy)
            a, b = (min(prev[1], py), max(prev[1], py)) if prev and prev[0] == px else (py, py)
            for y in range(a, b + 1):
                bits[y // 4][px // 2] |= DOTS[y % 4][px % 2]
                if colour[y // 4][px // 2] is None:
                    colour[y // 4][px // 2] = style
            prev = (px, py)
    return bits, colour


def cells(rows):
    """(bits, colour) per cell of braille_plot's rows of Segments."""
    bits, colour = [], []
    for row in rows:
        b, c = [], []
        for seg in row:
            style = None if seg.style is None else str(seg.style.color.name)
            for ch in seg.text:
                b.append(ord(ch) - 0x2800)
                c.append(style)
        bits.append(b)
        colour.append(c)
    return bits, colour


def test_the_raster_is_the_point_by_point_drawing():
    rng = random.Random(3)
    for trial in range(60):
        n = rng.randint(0, 1100)
        noisy = deque((i * 0.02, rng.gauss(0.0, 0.4)) for i in range(n))  # out of range too
        smooth = deque((i * 0.02, 0.2 * math.sin(i * 0.05)) for i in range(n))
        width, height = rng.randint(8, 100), rng.randint(1, 6)
        lo, hi = -rng.uniform(5.0, 30.0), rng.uniform(5.0, 30.0)
        series = [(noisy, "#00d7ff"), (smooth, "#ffd000")]
        t_end = n * 0.02
        rows = braille_plot(series, t_end, 20.0, width, height, lo, hi, 180 / math.pi)
        assert len(rows) == height
        want = reference(series, t_end, 20.0, width, height, lo, hi, 180 / math.pi)
        assert cells(rows) == want, trial


def test_an_empty_window_is_blank_braille():
    rows = braille_plot([(deque(), "#00d7ff")], 0.0, 20.0, 10, 2, -1.0, 1.0)
    assert cells(rows)[0] == [[0] * 10, [0] * 10]
