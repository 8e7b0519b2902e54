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
tabular models of ``M`` (with the expert's policy) and ``M'``. A scenario may take its
expert from a recorded dataset (``expert_dataset``) instead of planning one:
:func:`dataset_expert` is then its policy and support.

This module is data and the models made from it; running a scenario is
:mod:`centroid_gym.experiments.run`, the methods it runs :mod:`centroid_gym.experiments.methods`.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from centroid_gym._checks import check_choice, check_int, check_positive, describe
from centroid_gym._grid import CLIFFWALKING_DIRECTIONS, FROZENLAKE_DIRECTIONS, GRID_DIRECTIONS
from centroid_gym.behavior import MODELS

if TYPE_CHECKING:  # the models are made on demand: listing the scenarios imports no scipy
    import gymnasium as gym

    from centroid_gym.data import Demonstrations
    from centroid_gym.mdp import TabularMDP, TabularModel

__all__ = [
    "DYNAMICS_SHIFT",
    "MINIGRID_WRAPPER",
    "SCENARIOS",
    "SLIP_SCENARIOS",
    "SLIP_SWEEP",
    "EnvConfig",
    "Scenario",
    "SourceModel",
    "dataset_expert",
    "expert_demonstrations",
    "expert_support",
    "get_scenario",
    "load_expert_dataset",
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
    shift: Mapping[str, Any] | None = None
    """Options of ``centroid_envs.DynamicsShift`` (``action_permutation``, ``slip``,
    ``initial``) wrapped around the environment: the same environment with shifted
    dynamics; ``None``: none."""

    def __post_init__(self) -> None:
        # Options held read-only, arrays as tuples: two configs that make the same
        # environment compare equal however their options were written (a file's arrays).
        frozen = {str(k): _frozen(v) for k, v in dict(self.kwargs).items()}
        object.__setattr__(self, "kwargs", MappingProxyType(frozen))
        if self.shift is not None:
            shift = {str(k): _frozen(v) for k, v in dict(self.shift).items()}
            object.__setattr__(self, "shift", MappingProxyType(shift))


def _frozen(value: Any) -> Any:
    """Lists and tuples as tuples, nested (mappings copied as dicts)."""
    if isinstance(value, list | tuple):
        return tuple(_frozen(v) for v in value)
    if isinstance(value, Mapping):
        return {k: _frozen(v) for k, v in value.items()}
    return value


#: The wrapper that makes a MiniGrid environment tabular, as an entry point into the
#: environment suite: loaded by name (as Gymnasium loads the ids of
#: :mod:`centroid_gym.registration`), so the library imports nothing of the suite.
MINIGRID_WRAPPER = "centroid_envs.minigrid_tabular:MiniGridTabular"
#: The wrapper of ``EnvConfig.shift`` (a dynamics shift), loaded by name the same way.
DYNAMICS_SHIFT = "centroid_envs.wrappers:DynamicsShift"


def make_env(config: EnvConfig) -> gym.Env:
    """The environment ``config`` describes."""
    import gymnasium as gym
    from gymnasium.envs.registration import load_env_creator

    # Loading the wrapper imports MiniGrid, which registers its ids: before gym.make.
    wrapper = load_env_creator(MINIGRID_WRAPPER) if config.minigrid else None
    env = gym.make(config.id, **dict(config.kwargs))
    if wrapper is not None:
        env = wrapper(env, seed=config.layout_seed)
    if config.shift is not None:
        env = load_env_creator(DYNAMICS_SHIFT)(env, **dict(config.shift))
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
    """The source environment ``M``; its reward is the expert's true reward (unless the
    expert comes from an ``expert_dataset``)."""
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
    methods: tuple[str, ...] | None = None
    """The methods to run (names of :data:`~centroid_gym.experiments.methods.METHODS`);
    ``None``: every method that applies."""
    expert_dataset: str | None = None
    """A recorded expert instead of a planned one: the path of a dataset file
    (:meth:`~centroid_gym.Demonstrations.save`) or ``"minari:ID"`` (a local Minari
    dataset). Then the source's reward is not the expert's and there is no true reward:
    each seed draws ``n_episodes`` of the dataset's episodes, the prior criterion uses the
    feasible set of the dataset's empirical policy on the states it visits, and
    ``suboptimality`` is measured under the target environment's own reward (when it pays
    one). ``None``: the expert is planned for the source's reward."""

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
        methods, data = self.methods, self.expert_dataset
        if methods is not None:
            if isinstance(methods, str) or not all(isinstance(m, str) for m in methods):
                raise TypeError(f"methods must be a tuple of method names or None, got {describe(methods)}")
            object.__setattr__(self, "methods", tuple(methods))
        if data is not None and not (isinstance(data, str) and data):
            raise TypeError(f"expert_dataset must be a file path, 'minari:ID' or None, got {describe(data)}")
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


class SourceModel(NamedTuple):
    """What :func:`source_model` returns (it unpacks as ``source, pi_E = source_model(sc)``)."""

    model: TabularModel
    """The model of ``M`` with its true reward."""
    expert: np.ndarray
    """``(S, A)`` the expert's policy there, from the scenario's model of behaviour."""


def source_model(scenario: Scenario) -> SourceModel:
    """The model of ``M`` and the expert's policy there (deterministic in the scenario):
    planned for the source's reward, or the empirical policy of the expert dataset
    (:func:`dataset_expert`)."""
    from centroid_gym.behavior import expert_policy
    from centroid_gym.mdp import TabularMDP

    env = make_env(scenario.source)
    source = TabularMDP.from_env(env, gamma=scenario.gamma)
    env.close()
    if scenario.expert_dataset is not None:
        return SourceModel(source, dataset_expert(scenario, source.mdp)[0])
    pi_E = expert_policy(source.mdp, source.reward, model=scenario.model, temperature=scenario.temperature)
    return SourceModel(source, pi_E)


# -- an expert from a dataset --------------------------------------------------------------
#: Prefix of an ``expert_dataset`` that names a local Minari dataset instead of a file.
MINARI_PREFIX = "minari:"
#: ``pi_min`` of the empirical policy of an expert dataset (MCE and BIRL need ``log pi``).
DATASET_PI_MIN = 1e-6


def load_expert_dataset(ref: str) -> Demonstrations:
    """The :class:`~centroid_gym.Demonstrations` of an ``expert_dataset`` reference: a file
    of :meth:`~centroid_gym.Demonstrations.save`, or ``"minari:ID"`` (a local Minari dataset)."""
    from centroid_gym.data import Demonstrations

    if ref.startswith(MINARI_PREFIX):
        return Demonstrations.from_minari(ref[len(MINARI_PREFIX) :])
    return Demonstrations.load(ref)


@functools.lru_cache(maxsize=8)
def _read_dataset(ref: str, stamp: tuple[int, int] | None) -> Demonstrations:
    return load_expert_dataset(ref)


def expert_demonstrations(scenario: Scenario) -> Demonstrations:
    """The whole expert dataset of ``scenario`` (read once per version of the file)."""
    ref = scenario.expert_dataset
    if ref is None:
        raise ValueError(f"scenario {scenario.name!r} has no expert_dataset: its expert is planned")
    try:
        st = os.stat(ref)
        stamp = (st.st_mtime_ns, st.st_size)
    except OSError:
        stamp = None  # a Minari id (or a file gone: the reader says so)
    return _read_dataset(ref, stamp)


def dataset_expert(scenario: Scenario, mdp: TabularMDP) -> tuple[np.ndarray, np.ndarray]:
    """``(pi_E, visited)`` of a scenario whose expert is a dataset: the empirical policy of the
    whole dataset ``(S, A)`` (uniform on unvisited states; for MCE and BIRL clipped below at
    :data:`DATASET_PI_MIN` and renormalised, since their feasible sets need ``log pi``) and
    the states it visits ``(S,)``, the support of the prior's feasible set."""
    from centroid_gym.baselines._empirical import empirical_policy

    data = expert_demonstrations(scenario)
    if (data.n_states, data.n_actions) != (mdp.n_states, mdp.n_actions):
        raise ValueError(
            f"scenario {scenario.name!r}: expert_dataset {scenario.expert_dataset!r} has {data.n_states} "
            f"states and {data.n_actions} actions, the source {mdp.n_states} and {mdp.n_actions}"
        )
    pi, visited = empirical_policy(data)
    if scenario.model != "opt":
        pi = np.maximum(pi, DATASET_PI_MIN)
        pi /= pi.sum(axis=1, keepdims=True)
    return pi, visited


def expert_support(scenario: Scenario, mdp: TabularMDP) -> np.ndarray | None:
    """The support of the prior's feasible set given to the prior's functions: the dataset's
    visited states ``(S,)``, or ``None`` for a planned expert (its reachable states)."""
    return None if scenario.expert_dataset is None else dataset_expert(scenario, mdp)[1]


def target_model(scenario: Scenario, gamma: float) -> TabularModel:
    """The model of ``M'`` at discount ``gamma``: the target environment, mixed with the
    source's dynamics by ``target_mix`` and started at ``target_start`` when they are set."""
    from centroid_gym.mdp import TabularMDP, TabularModel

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
