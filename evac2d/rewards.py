"""Reward terms as pure functions, and their combination.

paper-semantics.md, "Robot move and reward": every term ``i`` has a weight
``w_i``; of the terms that apply this turn, ``R = sum(w_i R_i) / sum(w_i)``
over the applying terms whose weight is not 0, then clipped to ``[-1, 1]``.
Distances are in cells.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from evac2d.config import RewardWeights

SQRT2 = math.sqrt(2.0)


def combine(terms: Mapping[str, float], weights: RewardWeights) -> float:
    """Weighted mean of the applying ``terms`` (name -> value), clipped to [-1, 1].

    Terms whose weight is 0 drop out; with no weighted term the reward is 0.
    """
    total = 0.0
    weight_sum = 0.0
    for name, value in terms.items():
        w = getattr(weights, name)
        if w:
            total += w * value
            weight_sum += w
    if weight_sum == 0.0:
        return 0.0
    return min(1.0, max(-1.0, total / weight_sum))


def goal_term(d_prev: float, d_now: float, offset: float = 0.0) -> float:
    """``(d_prev - d_now) / sqrt(2) + offset``: progress toward the nearest exit."""
    return (d_prev - d_now) / SQRT2 + offset


def shaping_terms(robot_xy: np.ndarray, human_xy: np.ndarray, collect_distance: float,
                  map_side: float, weights: RewardWeights) -> dict[str, float]:
    """The shaping terms ``num_follow``, ``collect`` and ``hum_dist`` with non-zero weight.

    Args:
        robot_xy: The robot's position (cells), shape ``(2,)``.
        human_xy: Positions of the humans still inside (cells), shape ``(n, 2)``.
        collect_distance: Radius of "near" (cells).
        map_side: Side of the map in cells (20 in the paper), for ``hum_dist``.
        weights: Only terms with a non-zero weight are computed.

    Returns:
        Term name -> value, for the terms that apply.
    """
    terms: dict[str, float] = {}
    if not (weights.num_follow or weights.collect or weights.hum_dist):
        return terms
    n_inside = len(human_xy)
    dist = np.hypot(*(np.asarray(human_xy, dtype=float) - robot_xy).T) if n_inside else np.zeros(0)
    near = dist[dist <= collect_distance]
    if weights.num_follow:
        terms["num_follow"] = len(near) / n_inside if len(near) else -1.0
    if weights.collect:
        terms["collect"] = float(near.mean()) / collect_distance if len(near) else -1.0
    if weights.hum_dist and n_inside:
        diag = SQRT2 * map_side
        terms["hum_dist"] = min(1.0, max(-1.0, (diag - float(dist.max())) / diag - 0.5))
    return terms
