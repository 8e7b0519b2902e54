"""Baselines the paper compares the centroid with; each returns a policy ``(S, A)`` on
the target MDP (and the reward it planned with, where there is one)."""

__all__: list[str] = []
