"""The soak's figures: each process's threads, open files, children and memory over the run.

A process killed and started again by a fault is a new life (a new pid): each life is judged on
its own. Flat means: threads, open files and children end where they were once the process was
warm (its first sample after ``warm_s``), and memory's least-squares slope is small (MB/hour).
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np

__all__ = ["summarise_samples"]


def summarise_samples(samples: list[dict], warm_s: float = 60.0) -> dict:
    """``samples``: ``{"t", "role", "pid", "threads", "open_fds", "children", "rss_mb"}`` dicts.
    Per role, its longest life: how long, first (warm) and last and max of each count, and the
    RSS slope (MB/hour) and max-min (MB)."""
    lives: dict[tuple[str, int], list[dict]] = defaultdict(list)
    for sample in samples:
        lives[sample["role"], sample["pid"]].append(sample)
    figures = {}
    for role in sorted({role for role, _ in lives}):
        life = max((v for (r, _), v in lives.items() if r == role), key=lambda v: v[-1]["t"] - v[0]["t"])
        start = life[0]["t"]
        warm = [s for s in life if s["t"] - start >= warm_s] or life
        t = np.array([s["t"] for s in warm]) - start
        rss = np.array([s["rss_mb"] for s in warm])
        slope = float(np.polyfit(t / 3600.0, rss, 1)[0]) if len(warm) >= 3 and np.ptp(t) > 0 else None
        figures[role] = {
            "lives": sum(1 for r, _ in lives if r == role), "seconds": round(life[-1]["t"] - start, 1),
            "samples": len(life),
            **{name: {"warm": warm[0][name], "last": warm[-1][name], "max": max(s[name] for s in warm)}
               for name in ("threads", "open_fds", "children")},
            "rss_mb": {"warm": round(rss[0], 1), "last": round(rss[-1], 1), "max_minus_min": round(float(np.ptp(rss)), 1),
                       "slope_mb_per_hour": None if slope is None else round(slope, 1)},
        }
    return figures
