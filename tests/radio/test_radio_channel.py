"""One direction of the emulated radio (sitl/radio.py): delay, loss, bandwidth, corruption.

Statistical checks use fixed seeds and 4σ bounds stated next to each assert, so they fail by
chance with probability < 1e-4 for any seed, and never for the seeds used here.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.radio import Channel, ChannelConfig

T = 0.02  # 50 Hz frame


def tagged(i: int, size: int = 20) -> bytes:
    """A payload carrying its sequence number in its first 4 bytes."""
    return i.to_bytes(4, "little") + bytes(size - 4)


def tag(p: bytes) -> int:
    return int.from_bytes(p[:4], "little")


def drain(ch: Channel) -> list[tuple[float, bytes]]:
    """Everything in flight, with the delivery time of each copy (in delivery order)."""
    out = []
    while (t := ch.next_due()) is not None:
        out.extend((t, p) for p in ch.receive(t))
    return out


def channel(seed: int = 1, **kw) -> Channel:
    return Channel(ChannelConfig(**kw), np.random.default_rng(seed))


# ---------------------------------------------------------------- delay


def test_perfect_channel_delivers_at_once_in_order():
    ch = channel()
    for i in range(5):
        ch.send(tagged(i), 1.0)
    assert ch.next_due() == 1.0
    assert [tag(p) for p in ch.receive(1.0)] == list(range(5))
    assert ch.next_due() is None and ch.receive(2.0) == []
    assert ch.stats.sent == ch.stats.delivered == 5


def test_latency_is_exact():
    ch = channel(latency_s=0.05)
    ch.send(b"abc", 0.3)
    assert ch.next_due() == 0.3 + 0.05
    assert ch.receive(0.3499999) == []
    assert ch.receive(0.3 + 0.05) == [b"abc"]


def test_latency_in_whole_frames_never_slips_a_frame():
    # lockstep: frame k at k·T, latency 2 frames: each packet comes out exactly at frame k+2,
    # despite k·T + 0.04 and (k+2)·T differing in the last bit for some k
    ch = channel(latency_s=2 * T)
    got = {}
    for k in range(2000):
        t = k * T
        ch.send(tagged(k), t)
        for p in ch.receive(t):
            got[tag(p)] = k
    assert all(got[i] == i + 2 for i in range(1998))


def test_serialisation_time_adds_to_latency():
    # 57600 baud, 8N1: 10 bits a byte → 100 bytes take 1/57.6 s
    ch = channel(latency_s=0.01, baud=57600)
    ch.send(bytes(100), 2.0)
    assert ch.next_due() == pytest.approx(2.0 + 1000 / 57600 + 0.01, abs=1e-12)
    # a second packet offered at once waits behind the first
    ch.send(bytes(50), 2.0)
    times = [t for t, _ in drain(ch)]
    assert times[1] == pytest.approx(2.0 + 1500 / 57600 + 0.01, abs=1e-12)


def test_jitter_bounded_and_spread_when_sparse():
    # packets 0.1 s apart, jitter 30 ms: delay uniform in [L, L + J]
    L, J = 0.04, 0.03
    ch = channel(seed=3, latency_s=L, jitter_s=J)
    delays = []
    for k in range(4000):
        t = 0.1 * k
        ch.send(tagged(k), t)
        delays.extend(d - 0.1 * tag(p) for d, p in drain(ch))
    delays = np.array(delays)
    assert delays.min() >= L - 1e-12 and delays.max() <= L + J + 1e-12
    # uniform: mean L + J/2, sd J/√12; 4σ of the mean over 4000 samples
    assert abs(delays.mean() - (L + J / 2)) < 4 * J / math.sqrt(12 * 4000)
    assert delays.std() == pytest.approx(J / math.sqrt(12), rel=0.05)


def test_jitter_never_reorders_by_default():
    L, J = 0.02, 0.05  # jitter larger than the send interval
    ch = channel(seed=4, latency_s=L, jitter_s=J)
    received = []
    for k in range(3000):
        t = k * T
        ch.send(tagged(k), t)
        received.extend((t, tag(p)) for p in ch.receive(t))
    received.extend((t, tag(p)) for t, p in drain(ch))
    order = [i for _, i in received]
    assert order == sorted(order) == list(range(3000))
    # FIFO keeps the bound: a packet is never later than its own send time + L + J
    for t, i in received:
        assert t <= i * T + L + J + T + 1e-9  # + T: polled once a frame


def test_reorder_lets_jitter_swap_packets():
    ch = channel(seed=4, latency_s=0.02, jitter_s=0.05, reorder=True)
    for k in range(3000):
        ch.send(tagged(k), k * T)
    order = [tag(p) for _, p in drain(ch)]
    assert sorted(order) == list(range(3000))
    assert sum(a > b for a, b in zip(order, order[1:])) > 100


# ---------------------------------------------------------------- loss


def test_independent_loss_within_binomial_bounds():
    n, p = 20000, 0.1
    ch = channel(seed=5, loss=p)
    for k in range(n):
        ch.send(tagged(k), k * T)
    delivered = drain(ch)
    lost = n - len(delivered)
    assert ch.stats.lost_random == lost and ch.stats.lost_burst == 0
    assert abs(lost - n * p) <= 4 * math.sqrt(n * p * (1 - p))  # binomial, 4σ


def test_loss_one_and_zero():
    ch = channel(loss=1.0)
    ch.send(b"x", 0.0)
    assert ch.next_due() is None and ch.stats.lost_random == 1
    ch = channel(loss=1.0, burst_s=0.1)
    for k in range(10):
        ch.send(b"x", k * T)
    assert ch.stats.lost_burst == 10
    ch = channel(loss=0.0, burst_s=0.1)
    for k in range(10):
        ch.send(b"x", k * T)
    assert ch.stats.lost == 0


def runs(lost: np.ndarray) -> np.ndarray:
    """Lengths of the runs of consecutive True values."""
    x = np.concatenate(([0], lost.astype(np.int8), [0]))
    edges = np.flatnonzero(np.diff(x))
    return edges[1::2] - edges[0::2]


def test_gilbert_elliott_long_run_loss_and_outage_length():
    n, p, burst = 200_000, 0.1, 0.2
    cfg = ChannelConfig(loss=p, burst_s=burst)
    ch = Channel(cfg, np.random.default_rng(6))
    for k in range(n):
        ch.send(tagged(k), k * T)
    got = {tag(q) for _, q in drain(ch)}
    lost = np.array([k not in got for k in range(n)])
    assert ch.stats.lost_burst == lost.sum() and ch.stats.lost_random == 0

    # sampled every T, the chain has p_bb = p + (1-p)ρ, ρ = exp(-T/(burst (1-p))) its lag-1
    # correlation; the loss fraction's variance is p(1-p)/n · (1+ρ)/(1-ρ)
    p_gb, p_bg = cfg.burst_transitions(T)
    rho = 1.0 - p_gb - p_bg
    assert rho == pytest.approx(math.exp(-T / (burst * (1 - p))))
    sigma = math.sqrt(p * (1 - p) / n * (1 + rho) / (1 - rho))
    assert abs(lost.mean() - p) < 4 * sigma

    # outage runs are geometric with mean 1/p_bg packets (→ burst/T as T → 0)
    r = runs(lost)
    mean_run = 1.0 / p_bg
    sd_run = math.sqrt(1 - p_bg) / p_bg
    assert abs(r.mean() - mean_run) < 4 * sd_run / math.sqrt(len(r))
    assert mean_run * T == pytest.approx(burst, rel=0.06)  # 0.211 s for burst_s = 0.2 s


def test_packets_sent_together_share_an_outage():
    ch = channel(seed=7, loss=0.3, burst_s=0.1)
    for k in range(2000):
        for j in range(3):
            ch.send(tagged(3 * k + j), k * T)
    got = {tag(q) for _, q in drain(ch)}
    for k in range(2000):
        fate = {3 * k + j in got for j in range(3)}
        assert len(fate) == 1  # all three delivered or all three lost


# ---------------------------------------------------------------- bandwidth


def test_57600_baud_caps_throughput_and_overflow_drops():
    rate = 57600 / 10  # B/s
    ch = channel(seed=8, latency_s=0.03, jitter_s=0.01, baud=57600, queue_bytes=1024)
    sizes = [120, 80, 200]
    offered = 0
    deliveries = []
    for k in range(500):  # 10 s, ~9.2 kB/s offered: over-fed
        t = k * T
        for s in sizes[k % 3:] + sizes[:k % 3]:
            ch.send(bytes(s), t)
            offered += s
        assert ch.queue_bytes(t) <= 1024 + 1e-6
        deliveries.extend((t, len(p)) for p in ch.receive(t))
    deliveries.extend((t, len(p)) for t, p in drain(ch))
    st = ch.stats
    assert st.dropped_overflow > 0
    assert st.bytes_delivered + st.bytes_dropped == st.bytes_sent == offered
    assert 0 < st.max_queue_bytes <= 1024 + 1e-6

    # the exact bound, from true delivery times: bytes of packets i+1..j ≤ rate (d_j - d_i)
    ch2 = channel(seed=8, latency_s=0.03, jitter_s=0.01, baud=57600, queue_bytes=1024)
    for k in range(500):
        for s in sizes[k % 3:] + sizes[:k % 3]:
            ch2.send(bytes(s), k * T)
    d, n = map(np.array, zip(*((t, len(p)) for t, p in drain(ch2))))
    x = np.cumsum(n) - rate * d
    assert np.all(x[1:] <= np.minimum.accumulate(x)[:-1] + 1e-6)
    # and so any 1 s window receives ≤ 5760 B plus the packet already on the wire at its start
    lo = np.searchsorted(d, d - 1.0, side="right")
    window = np.cumsum(n) - np.concatenate(([0], np.cumsum(n)))[lo]
    assert window.max() <= rate + max(sizes)
    # long-run: the serialiser never idles while over-fed
    assert n.sum() / (d[-1] - d[0]) == pytest.approx(rate, rel=0.02)


def test_queue_drains_at_the_baud_rate():
    ch = channel(baud=9600, queue_bytes=500)
    ch.send(bytes(300), 0.0)
    assert ch.queue_bytes(0.0) == 300
    assert ch.queue_bytes(0.1) == pytest.approx(300 - 96)
    ch.send(bytes(300), 0.1)  # 204 + 300 > 500: dropped
    assert ch.stats.dropped_overflow == 1
    ch.send(bytes(290), 0.1)
    assert ch.stats.max_queue_bytes == pytest.approx(494)


# ---------------------------------------------------------------- corruption, duplicates


def test_corruption_flips_one_bit_per_hit_byte_at_the_rate():
    n_pkt, size, p = 4000, 100, 0.01
    ch = channel(seed=9, corrupt=p)
    for k in range(n_pkt):
        ch.send(bytes(size), k * T)
    out = [q for _, q in drain(ch)]
    assert len(out) == n_pkt  # corruption does not lose packets
    buf = np.frombuffer(b"".join(out), dtype=np.uint8)
    hit = buf[buf != 0]
    assert np.all(np.isin(hit, [1, 2, 4, 8, 16, 32, 64, 128]))  # one bit per hit byte
    assert set(np.log2(hit).astype(int)) == set(range(8))       # any bit can flip
    n = n_pkt * size
    assert abs(len(hit) - n * p) <= 4 * math.sqrt(n * p * (1 - p))  # binomial, 4σ
    assert ch.stats.bytes_corrupted == len(hit)
    corrupted_pkts = sum(any(q) for q in out)
    assert ch.stats.corrupted == corrupted_pkts
    # P(packet hit) = 1 - (1-p)^size
    q = 1 - (1 - p) ** size
    assert abs(corrupted_pkts - n_pkt * q) <= 4 * math.sqrt(n_pkt * q * (1 - q))


def test_duplicates_follow_their_original():
    n, p = 10000, 0.2
    ch = channel(seed=10, duplicate=p, baud=115200)
    for k in range(n):
        ch.send(tagged(k), k * T)
    order = [tag(q) for _, q in drain(ch)]
    dup = ch.stats.duplicated
    assert len(order) == n + dup == ch.stats.delivered
    assert abs(dup - n * p) <= 4 * math.sqrt(n * p * (1 - p))
    assert order == sorted(order)                       # each copy right behind its original
    assert sorted(set(order)) == list(range(n))


# ---------------------------------------------------------------- determinism, cost


def run(seed: int) -> tuple[list[tuple[float, bytes]], object]:
    ch = channel(seed=seed, latency_s=0.02, jitter_s=0.01, loss=0.05, burst_s=0.1, baud=57600,
                 queue_bytes=600, corrupt=1e-3, duplicate=0.05)
    out = []
    for k in range(1000):
        t = k * T
        ch.send(tagged(k, 90 + k % 50), t)
        ch.send(tagged(k, 40), t)
        out.extend((t, p) for p in ch.receive(t))
    return out + drain(ch), ch.stats


def test_deterministic_under_a_seed():
    a, sa = run(42)
    b, sb = run(42)
    c, _ = run(43)
    assert a == b and sa == sb
    assert a != c
    assert sa.lost_burst > 0 and sa.dropped_overflow > 0 and sa.corrupted > 0 \
        and sa.duplicated > 0


def test_stats_snapshot_is_independent():
    ch = channel()
    snap = ch.stats.snapshot()
    ch.send(b"x", 0.0)
    assert snap.sent == 0 and ch.stats.sent == 1
