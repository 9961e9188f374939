"""How many tasks a batch of drops is cut into: equal tasks dealt out in rounds of one per slot, so the workers
finish together, none above a size where progress (and what an interruption loses) would go by too large steps.
Used by the sweeps' batched fem tasks and by reliability's chunks of samples."""

from __future__ import annotations

import math


def task_size(count: int, slots: int, most: int, least: int = 1, per_slot: int = 1) -> int:
    """Items per task: ``count`` cut into rounds of ``slots x per_slot`` equal tasks, as few rounds as keep a
    task within ``most``; raised to ``least`` but never past an equal share per slot."""
    slots = max(1, int(slots))
    per_round = slots * per_slot
    rounds = max(1, math.ceil(count / (per_round * most)))
    size = math.ceil(count / (per_round * rounds))
    size = max(size, min(least, math.ceil(count / slots)))
    return max(1, size)


def chunks(items: list, size: int) -> list[list]:
    """``items`` in consecutive pieces of ``size`` (the last one shorter)."""
    return [items[i:i + size] for i in range(0, len(items), size)]
