"""The transfer scenarios: what the benchmarks, the command line and the demo run.

A :class:`Scenario` names a source environment with its true reward (the expert's), a
model of behaviour and its temperature, ``N`` trajectories of horizon ``H``, and a target
environment: its dynamics shift, start, discount(s), cost and budget. :data:`SCENARIOS`
holds the built-in ones (the paper's figures ``fig: experiments OPT`` and ``fig:
experiments BIRL``, appendix ``apx: compare with MCE``, appendix H.3 ``apx: exps more
difference`` (start outside the support, forbidden wall), pure start shifts and pure
discount shifts, the authors' released setup (forbidden column, same dynamics), a
CliffWalking slip sweep (:data:`SLIP_SWEEP`), and FrozenLake, CliffWalking, Taxi and
MiniGrid pairs). :func:`source_model` and :func:`target_model` turn a scenario into the
tabular models of ``M`` (with the expert's policy) and ``M'``.

This module is data and the models made from it; running a scenario is
:mod:`centroid_gym.experiments.run`, the methods it runs :mod:`centroid_gym.experiments.methods`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any

import gymnasium as gym
import numpy as np

from centroid_gym._checks import check_choice, check_int, check_positive, describe
from centroid_gym.behavior import MODELS, expert_policy
from centroid_gym.mdp import TabularMDP, TabularModel
from centroid_gym.plotting import CLIFFWALKING_DIRECTIONS, FROZENLAKE_DIRECTIONS, GRID_DIRECTIONS

__all__ = [
    "SCENARIOS",
    "SLIP_SCENARIOS",
    "SLIP_SWEEP",
    "EnvConfig",
    "Scenario",
    "get_scenario",
    "make_env",
    "source_model",
    "target_model",
]


@dataclass(frozen=True)
class EnvConfig:
    """How to make one environment: ``gym.make(id, **kwargs)``, optionally made tabular."""

    id: str
    """A registered Gymnasium id (``centroid_gym/GridWorld-v0``, ``FrozenLake-v1``, ...)."""
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    """Keyword options of the environment."""
    minigrid: bool = False
    """Wrap in ``centroid_envs.MiniGridTabular`` (a ``Discrete`` MiniGrid with a model)."""
    layout_seed: int | None = None
    """With ``minigrid``: the seed that fixes a layout drawn at random on each reset
    (``MiniGrid-FourRooms-v0``); ``None`` for fixed layouts."""


def make_env(config: EnvConfig) -> gym.Env:
    """The environment ``config`` describes (registering the suite first)."""
    import centroid_envs  # noqa: F401  (registers the centroid_gym/ ids)

    env = gym.make(config.id, **dict(config.kwargs))
    if config.minigrid:
        from centroid_envs import MiniGridTabular

        env = MiniGridTabular(env, seed=config.layout_seed)
    return env


def _is_number(x: Any) -> bool:
    return not isinstance(x, bool) and isinstance(x, int | float | np.integer | np.floating)


@dataclass(frozen=True)
class Scenario:
    """One transfer problem: expert in ``source``, policies scored in ``target``."""

    name: str
    """Registry key (``opt-reversed``, ...)."""
    title: str
    """One line for tables and figures."""
    source: EnvConfig
    """The source environment ``M``; its reward is the expert's true reward."""
    target: EnvConfig
    """The target environment ``M'``; its reward is the true reward there."""
    model: str
    """Model of behaviour of the expert: ``"opt"``, ``"mce"`` or ``"birl"``."""
    gamma: float
    """Discount of ``M`` (the expert's)."""
    target_gammas: tuple[float, ...]
    """Discounts ``gamma'`` of ``M'`` to evaluate (one result per discount)."""
    n_episodes: int
    """``N``, the number of demonstrations."""
    horizon: int
    """``H``, their length."""
    temperature: float = 1.0
    """``lambda`` (MCE) or ``beta`` (BIRL); unused by OPT."""
    target_start: int | None = None
    """Start state of ``M'`` (default: the target environment's start distribution)."""
    budget: float | None = None
    """Budget on the target environment's cost (``0`` with forbidden cells: a hard
    constraint); ``None``: no constraint."""
    target_mix: float | None = None
    """When set to ``w``: the dynamics of ``M'`` are ``(1 - w) P_M + w P_target`` (reward and
    cost mixed the same way), a shift of tunable size. CliffWalking's slippery floor
    moves sideways with probability 2/3, so ``w = 3q/2`` gives a sideways move with
    probability ``q``. ``None``: the target environment as it is."""
    grid: tuple[int, int] | None = None
    """``(rows, cols)`` for the policy panels, ``None`` when states are not cells."""
    directions: tuple[tuple[int, int], ...] = GRID_DIRECTIONS
    """``(d_row, d_col)`` of each action, for the panels."""
    note: str = ""
    """What to expect, said in advance."""

    def __post_init__(self) -> None:
        check_choice(self.model, MODELS, name="model")
        check_positive(self.temperature, name="temperature")
        check_int(self.n_episodes, name="n_episodes", minimum=1)
        check_int(self.horizon, name="horizon", minimum=1)
        if not self.target_gammas:
            raise ValueError("target_gammas must hold at least one discount, got none")
        # Checked here, not after the expert and its demonstrations are made.
        targets = [(f"target_gammas[{i}]", g) for i, g in enumerate(self.target_gammas)]
        for name, g in [("gamma", self.gamma), *targets]:
            if not _is_number(g):
                raise TypeError(f"{name} must be a number, got {describe(g)}")
            if not 0 <= g < 1:
                raise ValueError(f"{name} must be in [0, 1), got {g!r}")
        if self.target_mix is not None and not (_is_number(self.target_mix) and 0 <= self.target_mix <= 1):
            raise ValueError(f"target_mix must be a number in [0, 1] or None, got {self.target_mix!r}")
        if self.budget is not None:
            if not _is_number(self.budget):
                raise TypeError(f"budget must be a number or None, got {describe(self.budget)}")
            if not (np.isfinite(self.budget) and self.budget >= 0):
                raise ValueError(f"budget must be a finite number >= 0, got {self.budget!r}")

    def with_options(self, **changes: Any) -> Scenario:
        """A copy with some fields changed (``n_episodes=5`` for a quick run, ...)."""
        return replace(self, **changes)


def _grid(**kwargs: Any) -> EnvConfig:
    return EnvConfig("centroid_gym/GridWorld-v0", MappingProxyType({"size": 10, **kwargs}))


_REVERSED_NOTE = (
    "The centroid replays the expert's actions (their labels); under reversed arrows they move "
    "the other way, so whether it reaches the true goal depends on gamma' and is not promised."
)

_BUILTIN = (
    Scenario(
        name="opt-reversed",
        title="Fig. OPT: OPT expert, 10x10 grid, reversed M'",
        source=_grid(start=(4, 2), reward=[(4, 6)]),
        target=_grid(start=(4, 2), reward=[(4, 6)], reversed=True),
        model="opt",
        gamma=0.7,
        target_gammas=(0.7, 0.95),
        n_episodes=5,
        horizon=20,
        grid=(10, 10),
        note=_REVERSED_NOTE,
    ),
    Scenario(
        name="birl-reversed",
        title="Fig. BIRL: BIRL expert (beta 0.5), reversed M'",
        source=_grid(start=(7, 2), reward=[(3, 6)]),
        target=_grid(start=(7, 2), reward=[(3, 6)], reversed=True),
        model="birl",
        temperature=0.5,
        gamma=0.9,
        target_gammas=(0.7, 0.99),
        n_episodes=200,
        horizon=30,
        grid=(10, 10),
        note=_REVERSED_NOTE,
    ),
    Scenario(
        name="mce-reversed",
        title="Apx. MCE: MCE expert (lambda 0.5), reversed M'",
        source=_grid(start=(7, 2), reward=[(3, 6)]),
        target=_grid(start=(7, 2), reward=[(3, 6)], reversed=True),
        model="mce",
        temperature=0.5,
        gamma=0.9,
        target_gammas=(0.7, 0.99),
        n_episodes=200,
        horizon=30,
        grid=(10, 10),
        note=_REVERSED_NOTE,
    ),
    Scenario(
        name="outside-support-wall",
        title="Apx. H.3: start outside the support, forbidden wall",
        source=_grid(start=(2, 2), reward=[(2, 6)]),
        target=_grid(start=(9, 0), reward=[(2, 6)], forbidden=[(6, c) for c in range(7)]),
        model="birl",
        temperature=0.5,
        gamma=0.9,
        target_gammas=(0.9, 0.99),
        n_episodes=200,
        horizon=30,
        budget=0.0,
        grid=(10, 10),
        note="The centroid heads back to the nearest demonstrated states; the wall is a hard constraint.",
    ),
    Scenario(
        name="frozenlake",
        title="FrozenLake: slippery (1/3) to success rate 0.6",
        source=EnvConfig("FrozenLake-v1", MappingProxyType({"is_slippery": True})),
        target=EnvConfig("FrozenLake-v1", MappingProxyType({"is_slippery": True, "success_rate": 0.6})),
        model="opt",
        gamma=0.95,
        target_gammas=(0.95,),
        n_episodes=300,
        horizon=100,
        grid=(4, 4),
        directions=FROZENLAKE_DIRECTIONS,
    ),
    Scenario(
        name="cliffwalking",
        title="CliffWalking: deterministic to slippery",
        source=EnvConfig("CliffWalking-v1"),
        target=EnvConfig("CliffWalkingSlippery-v1"),
        model="opt",
        gamma=0.95,
        target_gammas=(0.95,),
        n_episodes=5,
        horizon=50,
        grid=(4, 12),
        directions=CLIFFWALKING_DIRECTIONS,
        note="The expert walks along the cliff edge; replaying that path in slippery dynamics falls.",
    ),
    Scenario(
        name="taxi",
        title="Taxi-v4: dry to rainy",
        source=EnvConfig("Taxi-v4"),
        target=EnvConfig("Taxi-v4", MappingProxyType({"is_rainy": True})),
        model="opt",
        gamma=0.95,
        target_gammas=(0.95,),
        n_episodes=300,
        horizon=50,
        note="Episodes terminate at the drop-off (a terminal state of the model).",
    ),
    Scenario(
        name="minigrid-distshift",
        title="MiniGrid: DistShift1 to DistShift2",
        source=EnvConfig("MiniGrid-DistShift1-v0", minigrid=True),
        target=EnvConfig("MiniGrid-DistShift2-v0", minigrid=True),
        model="opt",
        gamma=0.95,
        target_gammas=(0.95,),
        n_episodes=5,
        horizon=60,
    ),
)


def _two_goal_reward(size: int, near: tuple[int, int], far: tuple[int, int], near_value: float) -> tuple:
    """``(S, A)`` reward as nested tuples: ``near_value`` on every action of ``near``, 1 on ``far``."""
    r = np.zeros((size * size, 5))
    r[near[0] * size + near[1]] = near_value
    r[far[0] * size + far[1]] = 1.0
    return tuple(tuple(row) for row in r.tolist())


_START_NOTE = (
    "Pure start shift: same dynamics, discount and reward; the target starts in a corner the "
    "demonstrations (from (2, 2) to the goal) do not reach."
)
_DISCOUNT_REWARD = _two_goal_reward(10, (5, 2), (5, 9), 0.3)
_DISCOUNT_NOTE = (
    "Pure discount shift: a near cell pays 0.3, a far one 1; at gamma 0.5 the expert settles "
    "on the near cell, at gamma' 0.95 the far one is worth more."
)
_AUTHORS_NOTE = (
    "The authors' released setup: same dynamics and discount in M', start (4, 3), goal (3, 6), "
    "column 5 rows 0-5 forbidden as a hard constraint (cost 1, budget 0)."
)
_AUTHORS = {"start": (4, 3), "reward": [(3, 6)]}
_AUTHORS_WALL = [(r, 5) for r in range(6)]

_SHIFTS = (
    *(
        Scenario(
            name=f"start-shift-{model}",
            title=f"Start shift only: {model.upper()} expert from (2, 2), target starts at (9, 0)",
            source=_grid(start=(2, 2), reward=[(2, 6)]),
            target=_grid(start=(9, 0), reward=[(2, 6)]),
            model=model,
            temperature=0.5,
            gamma=0.9,
            target_gammas=(0.9,),
            n_episodes=5 if model == "opt" else 100,
            horizon=30,
            grid=(10, 10),
            note=_START_NOTE,
        )
        for model in ("opt", "mce", "birl")
    ),
    *(
        Scenario(
            name=f"discount-shift-{model}",
            title=f"Discount shift only: {model.upper()} expert at gamma 0.5, two goals",
            source=_grid(start=(5, 0), reward=_DISCOUNT_REWARD),
            target=_grid(start=(5, 0), reward=_DISCOUNT_REWARD),
            model=model,
            temperature=0.05,
            gamma=0.5,
            target_gammas=(0.7, 0.95),
            n_episodes=5 if model == "opt" else 200,
            horizon=30,
            grid=(10, 10),
            note=_DISCOUNT_NOTE,
        )
        for model in ("opt", "birl")
    ),
    *(
        Scenario(
            name=f"authors-{model}",
            title=f"The authors' setup: {model.upper()} expert, forbidden column, same dynamics",
            source=_grid(**_AUTHORS),
            target=_grid(**_AUTHORS, forbidden=_AUTHORS_WALL),
            model=model,
            temperature=0.5,
            gamma=0.8,
            target_gammas=(0.8,),
            n_episodes=5 if model == "opt" else 200,
            horizon=30,
            budget=0.0,
            grid=(10, 10),
            note=_AUTHORS_NOTE,
        )
        for model in ("opt", "birl")
    ),
)

#: Probabilities ``q`` of a sideways move in the CliffWalking slip sweep.
SLIP_SWEEP = (0.0, 0.05, 0.1, 0.2, 1.0 / 3.0, 0.5, 2.0 / 3.0)


def _slip_name(q: float) -> str:
    return f"cliff-slip-{q:.2f}"


_SWEEP = tuple(
    Scenario(
        name=_slip_name(q),
        title=f"CliffWalking slip sweep: sideways move with probability {q:.2f}",
        source=EnvConfig("CliffWalking-v1"),
        target=EnvConfig("CliffWalkingSlippery-v1"),
        model="opt",
        gamma=0.95,
        target_gammas=(0.95,),
        n_episodes=5,
        horizon=50,
        target_mix=1.5 * q,
        grid=(4, 12),
        directions=CLIFFWALKING_DIRECTIONS,
        note="Only the probability of a sideways move changes; at 2/3 it is CliffWalkingSlippery.",
    )
    for q in SLIP_SWEEP
)

#: Names of the slip-sweep scenarios, in the order of :data:`SLIP_SWEEP`.
SLIP_SCENARIOS = tuple(sc.name for sc in _SWEEP)

#: The built-in scenarios by name (read-only).
SCENARIOS: Mapping[str, Scenario] = MappingProxyType({s.name: s for s in (*_BUILTIN, *_SHIFTS, *_SWEEP)})


def get_scenario(name: str) -> Scenario:
    """The built-in scenario called ``name``; the error lists the known names."""
    if not isinstance(name, str) or name not in SCENARIOS:
        raise ValueError(f"scenario must be one of {', '.join(SCENARIOS)}, got {name!r}")
    return SCENARIOS[name]


def source_model(scenario: Scenario) -> tuple[TabularModel, np.ndarray]:
    """The model of ``M`` and the expert's policy there (deterministic in the scenario)."""
    env = make_env(scenario.source)
    source = TabularMDP.from_env(env, gamma=scenario.gamma)
    env.close()
    pi_E = expert_policy(source.mdp, source.reward, model=scenario.model, temperature=scenario.temperature)
    return source, pi_E


def target_model(scenario: Scenario, gamma: float) -> TabularModel:
    """The model of ``M'`` at discount ``gamma``: the target environment, mixed with the
    source's dynamics by ``target_mix`` and started at ``target_start`` when they are set."""
    env = make_env(scenario.target)
    model = TabularMDP.from_env(env, gamma=gamma)
    env.close()
    if scenario.target_mix is not None:
        env = make_env(scenario.source)
        base = TabularMDP.from_env(env, gamma=gamma)
        env.close()
        if not np.array_equal(base.mdp.terminal, model.mdp.terminal):
            raise ValueError(
                f"scenario {scenario.name!r}: target_mix needs the same terminal states in M and M'"
            )
        w = float(scenario.target_mix)
        P = (1.0 - w) * base.mdp.sparse_transitions() + w * model.mdp.sparse_transitions()
        mdp = TabularMDP(P, model.mdp.initial, gamma, terminal=model.mdp.terminal)
        model = TabularModel(
            mdp, (1.0 - w) * base.reward + w * model.reward, (1.0 - w) * base.cost + w * model.cost
        )
    if scenario.target_start is not None:
        model = model._replace(mdp=model.mdp.with_initial(scenario.target_start))
    return model
