"""rabbit's part of the benchmark (`python -m bipedsim bench`; bipedsim.bench.WalkerBench): the
whole run rabbit for 10 s (its Jacobians and stride map have no rows of their own yet)."""

from __future__ import annotations

from ..bench import WalkerBench

BENCH = WalkerBench(runs=(("rabbit", "rabbit", {}, {"steps": None, "duration": 10.0}, "realtime_factor"),))
