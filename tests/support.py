"""Plain-Python helpers shared by the tests (independent of the package's tensor code)."""

from __future__ import annotations

import math
from collections import deque


def bfs_over_known(feedback, goal_cell: int, num_states: int) -> list[float]:
    """Steps to ``goal_cell`` over the observed moves ``s -> F[s][a]`` (BFS backwards from the goal)."""
    preds = [[] for _ in range(num_states)]
    for s in range(num_states):
        for x in feedback[s]:
            if x >= 0:
                preds[x].append(s)
    dist = [math.inf] * num_states
    dist[goal_cell] = 0.0
    queue = deque([goal_cell])
    while queue:
        c = queue.popleft()
        for p in preds[c]:
            if dist[p] == math.inf:
                dist[p] = dist[c] + 1.0
                queue.append(p)
    return dist
