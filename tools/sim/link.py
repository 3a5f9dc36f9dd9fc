"""Wi-Fi link between the vehicles: fixed latency, random packet loss and total
outage windows (thesis 6.2: measured latency < 75 ms). Deterministic given the rng."""
from __future__ import annotations

import heapq
from collections import Counter
from itertools import count

import numpy as np


class Link:
    """send(t, msg) queues msg for delivery at t + delay unless it is lost;
    receive(t) returns, oldest first, everything delivered by time t (s)."""

    def __init__(self, delay_s: float, loss: float, rng: np.random.Generator, outages=()):
        if delay_s < 0 or not 0 <= loss < 1:
            raise ValueError(f"Link needs delay >= 0 and 0 <= loss < 1, got {delay_s}, {loss}")
        self.delay, self.loss, self.rng = float(delay_s), float(loss), rng
        self.outages = [(float(a), float(b)) for a, b in outages]
        self._q: list = []
        self._n = count()
        self.stats: Counter = Counter(delivered=0)  # receive() skips the count when nothing is due

    def down(self, t: float) -> bool:
        return any(a <= t < b for a, b in self.outages)

    def send(self, t: float, msg) -> None:
        self.stats["sent"] += 1
        if self.outages and self.down(t):
            self.stats["lost_outage"] += 1
            return
        if self.rng.random() < self.loss:
            self.stats["lost_random"] += 1
            return
        heapq.heappush(self._q, (t + self.delay, next(self._n), msg))

    def receive(self, t: float) -> list:
        if not (self._q and self._q[0][0] <= t + 1e-9):
            return []  # the common case at 50 Hz: nothing due
        out = []
        while self._q and self._q[0][0] <= t + 1e-9:
            out.append(heapq.heappop(self._q)[2])
        self.stats["delivered"] += len(out)
        return out
