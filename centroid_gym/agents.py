"""Agents that learn on the recovered reward by interacting with an environment.

The centroid is a plain ``(S, A)`` reward, so *any* agent can use it once
:class:`~centroid_gym.CentroidReward` has put it into the environment:

* :class:`QLearning`, a model-free tabular learner (epsilon-greedy, a learning-rate
  schedule), shows that no planner or model is needed;
* :func:`train_sb3` trains a Stable-Baselines3 algorithm (DQN, PPO, A2C, ...), and
  :func:`sb3_policy_table` reads its policy back as an ``(S, A)`` table that
  :func:`centroid_gym.policy_evaluation` scores exactly under any reward.

The recipe (SB3's ``Monitor`` sits *inside* the reward wrapper, so it logs the true
return while the agent learns from the centroid)::

    from stable_baselines3.common.monitor import Monitor
    env = cg.CentroidReward(Monitor(target_env), centroid)
    model = cg.train_sb3("dqn", env, total_timesteps=50_000, seed=0)
    pi = cg.sb3_policy_table(model, env)

With that order SB3's ``evaluate_policy`` and ``EvalCallback`` report the *true*
(environment) return, while the agent optimises the centroid: :func:`evaluate_returns`
gives both per episode, and ``policy_value`` on ``pi`` gives both exactly.
"""

from __future__ import annotations

import contextlib
import logging
import math
from collections.abc import Callable, Iterator
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from centroid_gym import _progress
from centroid_gym._checks import check_int, check_positive, describe
from centroid_gym.planning import greedy_policy
from centroid_gym.states import StateFn, state_mapper

__all__ = ["EpisodeReturns", "QLearning", "evaluate_returns", "sb3_policy_table", "train_sb3"]

logger = logging.getLogger(__name__)


class QLearning:
    """Tabular Q-learning with epsilon-greedy exploration (Watkins' update).

    ``Q(s, a) <- Q(s, a) + alpha (r + gamma max_a' Q(s', a') - Q(s, a))``, with no
    bootstrap after a *terminating* step (a terminal state is worth 0, the termination
    convention of :mod:`centroid_gym.mdp`) and a bootstrap after a truncated one (the
    time limit is not part of the model).

    Options are set here; :meth:`learn` fits on an environment; learned values end in
    ``_`` (scikit-learn style).

    Args:
        gamma: discount in ``[0, 1)``.
        learning_rate: a constant ``alpha`` in ``(0, 1]``; ``"visits"`` for
            ``alpha = 1 / n(s, a)^lr_power`` (``n`` the updates of that pair so far,
            convergent for ``lr_power`` in ``(0.5, 1]``); or a callable
            ``alpha(step) -> float`` of the global step.
        lr_power: exponent of the ``"visits"`` schedule.
        epsilon_start, epsilon_end: exploration rate, decayed linearly from the first
            to the second over ``exploration_fraction * total_steps`` steps.
        exploration_fraction: in ``(0, 1]``.
        initial_q: initial value of every ``Q(s, a)`` (optimism helps exploration).
        state_fn: optional ``state_fn(env, obs) -> int`` for non-``Discrete``
            observations (see :func:`centroid_gym.state_mapper`).

    Attributes (after :meth:`learn`):
        q_: ``(S, A)`` float64 action values.
        visits_: ``(S, A)`` int64 number of updates of each pair.
        n_steps_: environment steps taken; n_episodes_: episodes finished.
    """

    def __init__(
        self,
        *,
        gamma: float = 0.99,
        learning_rate: float | str | Callable[[int], float] = "visits",
        lr_power: float = 0.8,
        epsilon_start: float = 1.0,
        epsilon_end: float = 0.05,
        exploration_fraction: float = 0.5,
        initial_q: float = 0.0,
        state_fn: StateFn | None = None,
    ) -> None:
        gamma = float(gamma) if isinstance(gamma, int | float | np.floating) else gamma
        if not isinstance(gamma, float) or not 0.0 <= gamma < 1.0:
            raise ValueError(f"gamma must be a number in [0, 1), got {gamma!r}")
        if isinstance(learning_rate, str):
            if learning_rate != "visits":
                raise ValueError(
                    f"learning_rate must be a number in (0, 1], 'visits' or a callable, got {learning_rate!r}"
                )
        elif not callable(learning_rate):
            lr = check_positive(learning_rate, name="learning_rate")
            if lr > 1.0:
                raise ValueError(f"learning_rate must lie in (0, 1], got {learning_rate!r}")
        lr_power = check_positive(lr_power, name="lr_power")
        if lr_power > 1.0:
            raise ValueError(f"lr_power must lie in (0, 1], got {lr_power!r}")
        for name, value in (("epsilon_start", epsilon_start), ("epsilon_end", epsilon_end)):
            if isinstance(value, bool) or not isinstance(value, int | float) or not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be a number in [0, 1], got {value!r}")
        exploration_fraction = check_positive(exploration_fraction, name="exploration_fraction")
        if exploration_fraction > 1.0:
            raise ValueError(f"exploration_fraction must lie in (0, 1], got {exploration_fraction!r}")
        finite = isinstance(initial_q, int | float) and math.isfinite(initial_q)
        if isinstance(initial_q, bool) or not finite:
            raise ValueError(f"initial_q must be a finite number, got {initial_q!r}")
        self.gamma = gamma
        self.learning_rate = learning_rate
        self.lr_power = lr_power
        self.epsilon_start = float(epsilon_start)
        self.epsilon_end = float(epsilon_end)
        self.exploration_fraction = exploration_fraction
        self.initial_q = float(initial_q)
        self.state_fn = state_fn

    def learn(self, env: gym.Env, total_steps: int, *, seed: int, progress: bool | None = None) -> QLearning:
        """Interact with ``env`` for ``total_steps`` steps and learn ``q_``.

        The first reset uses ``seed``; later episodes continue the environment's random
        stream. Exploration draws from ``numpy.random.default_rng(seed)``: the same seed
        and environment give the same ``q_``, bit for bit. Episodes still running at the
        end are left unfinished. Calling ``learn`` again starts afresh. ``progress``:
        a bar over the steps (``None``: on a terminal only, see the command line's rule).

        Returns:
            ``self``.
        """
        total_steps = check_int(total_steps, name="total_steps", minimum=1)
        seed = check_int(seed, name="seed", minimum=0)
        if not isinstance(env.action_space, spaces.Discrete):
            raise TypeError(f"QLearning needs a Discrete action space, got {env.action_space!r}")
        to_state, S = state_mapper(env, self.state_fn)
        A, a0 = int(env.action_space.n), int(env.action_space.start)
        rng = np.random.default_rng(seed)
        # Python lists: scalar reads and writes on them are far cheaper than on numpy
        # arrays, and this loop runs once per environment step.
        q = [[self.initial_q] * A for _ in range(S)]
        visits = [[0] * A for _ in range(S)]
        decay_steps = max(1, int(self.exploration_fraction * total_steps))
        eps0, eps1 = self.epsilon_start, self.epsilon_end
        schedule, power = self.learning_rate, self.lr_power
        gamma = self.gamma
        # Random numbers in blocks: one for exploring, one for the random action, one for
        # breaking ties among greedy actions.
        block = 4096
        n_episodes = 0
        obs, _ = env.reset(seed=seed)
        s = to_state(obs)
        bar = _progress.progress_bar(total=total_steps, desc="q-learning", progress=progress, unit="step")
        for step in range(total_steps):
            if step % block == 0:
                bar.update(min(block, total_steps - step))
                u_explore = rng.random(block).tolist()
                u_action = rng.integers(A, size=block).tolist()
                u_tie = rng.random(block).tolist()
            k = step % block
            eps = eps1 + (eps0 - eps1) * max(0.0, 1.0 - step / decay_steps)
            row = q[s]
            if u_explore[k] < eps:
                a = u_action[k]
            else:
                best = max(row)
                ties = [i for i in range(A) if row[i] == best]
                a = ties[int(u_tie[k] * len(ties))] if len(ties) > 1 else ties[0]
            obs, r, terminated, truncated, _ = env.step(a + a0)
            s_next = to_state(obs)
            visits[s][a] += 1
            if schedule == "visits":
                alpha = visits[s][a] ** -power
            elif callable(schedule):
                alpha = float(schedule(step))
                if not 0.0 < alpha <= 1.0:  # a NaN or negative rate would corrupt q_ quietly
                    raise ValueError(f"learning_rate({step}) must return a number in (0, 1], got {alpha!r}")
            else:
                alpha = float(schedule)
            target = float(r) if terminated else float(r) + gamma * max(q[s_next])
            row[a] += alpha * (target - row[a])
            if terminated or truncated:
                n_episodes += 1
                obs, _ = env.reset()
                s = to_state(obs)
            else:
                s = s_next
        bar.close()
        self.q_ = np.array(q, dtype=np.float64)
        self.visits_ = np.array(visits, dtype=np.int64)
        self.n_steps_ = total_steps
        self.n_episodes_ = n_episodes
        return self

    def policy(self) -> np.ndarray:
        """The greedy policy of ``q_``: ``(S, A)`` one-hot, ties to the lowest index."""
        if not hasattr(self, "q_"):
            raise RuntimeError("QLearning.policy() needs learn() first")
        return greedy_policy(self.q_, atol=0.0)


# -- Stable-Baselines3 ---------------------------------------------------------------------
def _sb3_algorithm(algo: Any) -> type:
    import stable_baselines3 as sb3

    if isinstance(algo, str):
        known = {name.lower(): getattr(sb3, name) for name in ("A2C", "DQN", "PPO")}
        if algo.lower() not in known:
            raise ValueError(f"algo must be one of {sorted(known)} or an SB3 algorithm class, got {algo!r}")
        return known[algo.lower()]
    from stable_baselines3.common.base_class import BaseAlgorithm

    if isinstance(algo, type) and issubclass(algo, BaseAlgorithm):
        return algo
    raise TypeError(f"algo must be an algorithm name or an SB3 algorithm class, got {describe(algo)}")


@contextlib.contextmanager
def _torch_threads(n: int | None) -> Iterator[None]:
    """Run the block with ``torch.set_num_threads(n)``, then restore the old setting."""
    if n is None:
        yield
        return
    import torch

    old = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(old)


def train_sb3(
    algo: Any,
    env: gym.Env,
    *,
    total_timesteps: int,
    seed: int | None = None,
    policy: str = "MlpPolicy",
    device: str = "cpu",
    verbose: int = 0,
    callback: Any = None,
    progress_bar: bool | None = None,
    log_interval: int | None = None,
    tb_log_name: str | None = None,
    torch_threads: int | None = 1,
    **kwargs: Any,
) -> Any:
    """Train a Stable-Baselines3 algorithm on ``env`` (typically
    ``CentroidReward(Monitor(target_env), centroid)``): ``cls(policy, env, ...)`` then
    ``model.learn(total_timesteps, ...)``, with SB3's own options passed where SB3 takes
    them.

    Args:
        algo: ``"dqn"``, ``"ppo"``, ``"a2c"`` or any SB3 algorithm class.
        env: the environment (or an SB3 ``VecEnv``).
        total_timesteps: environment steps, >= 1.
        seed: seeds SB3 (torch, numpy and the environment, through ``set_random_seed``);
            ``None``, SB3's default, leaves them unseeded.
        policy: the SB3 policy name.
        device: torch device (``"cpu"`` by default: small MLPs gain nothing from a GPU).
        verbose: SB3's verbosity (constructor), 0 by default.
        callback: SB3 callback(s) for ``learn()`` (``EvalCallback``, a list, ...).
        progress_bar: SB3's progress bar (rich, through tqdm) during ``learn()``, drawn on
            standard error like every bar of the library (SB3's ``learn(progress_bar=True)``
            would draw it on standard output); ``None``: shown on a terminal, off in pipes
            and when ``CI`` is set.
        log_interval, tb_log_name: passed to ``learn()`` when given (SB3's defaults
            otherwise); ``tensorboard_log`` goes to the constructor through ``kwargs``.
        torch_threads: torch's CPU threads while learning, restored afterwards. ``1`` by
            default: for the small MLPs of tabular tasks more threads only add
            synchronisation (5,000 DQN steps took 72 s with 2 threads and 23 s with 1 on a
            2-core machine). ``None`` leaves torch's setting alone.
        **kwargs: hyper-parameters for the algorithm's constructor (``gamma``,
            ``learning_rate``, ``tensorboard_log``, ...).

    Returns:
        The trained SB3 model.
    """
    cls = _sb3_algorithm(algo)
    total_timesteps = check_int(total_timesteps, name="total_timesteps", minimum=1)
    if seed is not None:
        seed = check_int(seed, name="seed", minimum=0)
    verbose = check_int(verbose, name="verbose", minimum=0)
    if torch_threads is not None:
        torch_threads = check_int(torch_threads, name="torch_threads", minimum=1)
    shown = _progress.show_progress(progress_bar)
    # SB3's own bar (learn(progress_bar=True)) draws on rich's default console, standard
    # output; the library's rule puts bars on standard error, so it passes its own.
    learn_kwargs: dict[str, Any] = {
        "callback": _with_stderr_bar(callback) if shown else callback,
        "progress_bar": False,
    }
    if log_interval is not None:
        learn_kwargs["log_interval"] = check_int(log_interval, name="log_interval", minimum=1)
    if tb_log_name is not None:
        if not isinstance(tb_log_name, str):
            raise TypeError(f"tb_log_name must be a string, got {describe(tb_log_name)}")
        learn_kwargs["tb_log_name"] = tb_log_name
    logger.debug("%s: %d steps, %s torch threads", cls.__name__, total_timesteps, torch_threads)
    with _torch_threads(torch_threads):
        model = cls(policy, env, seed=seed, device=device, verbose=verbose, **kwargs)
        model.learn(total_timesteps=total_timesteps, **learn_kwargs)
    return model


def _with_stderr_bar(callback: Any) -> Any:
    """``callback`` (``None``, a callback, a list of them or a function, as ``learn`` takes)
    followed by SB3's progress bar drawn on standard error."""
    import warnings

    from rich.console import Console
    from stable_baselines3.common.callbacks import (
        BaseCallback,
        CallbackList,
        ConvertCallback,
        ProgressBarCallback,
    )
    from tqdm import TqdmExperimentalWarning
    from tqdm.rich import tqdm as rich_tqdm

    class StderrProgressBar(ProgressBarCallback):
        """SB3's ``ProgressBarCallback`` on a rich console of standard error."""

        def _on_training_start(self) -> None:
            with warnings.catch_warnings():  # "rich is experimental/alpha", as SB3 silences it
                warnings.simplefilter("ignore", TqdmExperimentalWarning)
                total = self.locals["total_timesteps"] - self.model.num_timesteps
                self.pbar = rich_tqdm(total=total, options={"console": Console(stderr=True)})

    bar = StderrProgressBar()
    if callback is None:
        return bar
    if isinstance(callback, list):
        callback = CallbackList(callback)
    elif not isinstance(callback, BaseCallback):
        callback = ConvertCallback(callback)
    return CallbackList([callback, bar])


class EpisodeReturns(NamedTuple):
    """Per-episode returns of a policy in a ``CentroidReward`` environment, under both rewards."""

    centroid: np.ndarray
    """``(n,)`` float64: the undiscounted return under the centroid (what the agent optimises)."""
    original: np.ndarray
    """``(n,)`` float64: the undiscounted return under the environment's own reward."""
    lengths: np.ndarray
    """``(n,)`` int64: the number of steps of each episode."""


def evaluate_returns(
    model: Any,
    env: gym.Env,
    *,
    n_episodes: int = 10,
    deterministic: bool = True,
    seed: int | None = None,
    max_steps: int = 100_000,
) -> EpisodeReturns:
    """Run ``model`` for ``n_episodes`` episodes in ``env`` and return each episode's
    return under the centroid *and* under the environment's own reward.

    ``env`` is a :class:`~centroid_gym.CentroidReward` environment (possibly inside other
    wrappers that keep its reward and ``info``): the reward ``step`` returns is the
    centroid's and ``info["original_reward"]`` the environment's. SB3's
    ``evaluate_policy`` reports only one of them (the true one when ``Monitor`` sits
    inside the reward wrapper); this reports both.

    ``env`` may also be an SB3 ``VecEnv`` whose reward is the centroid's and whose infos
    hold ``original_reward``: a :class:`~centroid_gym.VecCentroidReward` (or
    :class:`~centroid_gym.VecLearnedCentroidReward`), or a ``VecEnv`` of
    ``CentroidReward`` environments. As in ``evaluate_policy``, environment ``i`` of
    ``n`` runs ``(n_episodes + i) // n`` episodes (so short episodes are not
    over-represented), the model gets the batch of observations with its recurrent
    ``state`` and ``episode_start``, and the episodes come back in the order they end.

    Args:
        model: anything with SB3's ``predict(obs, deterministic=...) -> (action, state)``
            (for a ``VecEnv``: SB3's signature, with ``state`` and ``episode_start``).
        env: the environment, or an SB3 ``VecEnv``.
        n_episodes: episodes to run, >= 1.
        deterministic: passed to ``predict``.
        seed: seed of the first reset (later episodes continue the env's stream); for a
            ``VecEnv``, ``VecEnv.seed(seed)`` (environment ``i`` gets ``seed + i``).
        max_steps: refuse to run an episode longer than this (an env without a time
            limit and a policy that never ends it).

    Raises:
        ValueError: if ``env`` reports no ``original_reward`` (no ``CentroidReward`` in it),
            or an episode exceeds ``max_steps``.
    """
    n_episodes = check_int(n_episodes, name="n_episodes", minimum=1)
    max_steps = check_int(max_steps, name="max_steps", minimum=1)
    if not isinstance(deterministic, bool | np.bool_):
        raise TypeError(f"deterministic must be True or False, got {describe(deterministic)}")
    if seed is not None:
        seed = check_int(seed, name="seed", minimum=0)
    if not hasattr(model, "predict"):
        raise TypeError(f"model must have predict(obs, deterministic=...), got {describe(model)}")
    if not isinstance(env, gym.Env):
        from stable_baselines3.common.vec_env import VecEnv

        if isinstance(env, VecEnv):
            return _evaluate_vec(model, env, n_episodes, deterministic, seed, max_steps)
        raise TypeError(f"env must be a gymnasium.Env or a Stable-Baselines3 VecEnv, got {describe(env)}")
    centroid = np.zeros(n_episodes)
    original = np.zeros(n_episodes)
    lengths = np.zeros(n_episodes, dtype=np.int64)
    for i in range(n_episodes):
        obs, _ = env.reset(seed=seed if i == 0 else None)
        done = False
        while not done:
            if lengths[i] >= max_steps:
                raise ValueError(
                    f"episode {i} ran past max_steps={max_steps}; raise max_steps or add a time limit"
                )
            action, _ = model.predict(obs, deterministic=deterministic)
            obs, r, terminated, truncated, info = env.step(_as_action(action))
            if "original_reward" not in info:
                raise ValueError(_NO_ORIGINAL)
            centroid[i] += float(r)
            original[i] += float(info["original_reward"])
            lengths[i] += 1
            done = terminated or truncated
    return EpisodeReturns(centroid, original, lengths)


_NO_ORIGINAL = "env must be a CentroidReward environment: its step info has no 'original_reward'"


def _evaluate_vec(
    model: Any, venv: Any, n_episodes: int, deterministic: bool, seed: int | None, max_steps: int
) -> EpisodeReturns:
    """:func:`evaluate_returns` on a ``VecEnv`` (the episode split of SB3's ``evaluate_policy``)."""
    n = venv.num_envs
    targets = np.array([(n_episodes + i) // n for i in range(n)], dtype=np.int64)
    done_count = np.zeros(n, dtype=np.int64)
    run_c, run_o, run_l = np.zeros(n), np.zeros(n), np.zeros(n, dtype=np.int64)
    centroid: list[float] = []
    original: list[float] = []
    lengths: list[int] = []
    if seed is not None:
        venv.seed(seed)
    obs = venv.reset()
    state, episode_start = None, np.ones(n, dtype=bool)
    while (done_count < targets).any():
        if run_l.max() >= max_steps:
            raise ValueError(
                f"an episode of env {int(run_l.argmax())} ran past max_steps={max_steps}; raise max_steps "
                "or add a time limit"
            )
        actions, state = model.predict(
            obs, state=state, episode_start=episode_start, deterministic=deterministic
        )
        obs, rewards, dones, infos = venv.step(actions)
        for i in range(n):
            if done_count[i] >= targets[i]:
                continue
            if "original_reward" not in infos[i]:
                raise ValueError(
                    "env must be a VecCentroidReward (or a VecEnv of CentroidReward environments): its "
                    "step infos have no 'original_reward'"
                )
            run_c[i] += float(rewards[i])
            run_o[i] += float(infos[i]["original_reward"])
            run_l[i] += 1
            if dones[i]:
                centroid.append(run_c[i])
                original.append(run_o[i])
                lengths.append(int(run_l[i]))
                done_count[i] += 1
                run_c[i] = run_o[i] = 0.0
                run_l[i] = 0
        episode_start = np.asarray(dones, dtype=bool)
    return EpisodeReturns(np.array(centroid), np.array(original), np.array(lengths, dtype=np.int64))


def _as_action(action: Any) -> Any:
    """SB3's ``predict`` returns a 0-d (or 1-element) array for one observation: an int."""
    arr = np.asarray(action)
    return int(arr.reshape(-1)[0]) if arr.dtype.kind in "iu" and arr.size == 1 else action


def sb3_policy_table(model: Any, env: gym.Env | None = None, *, deterministic: bool = True) -> np.ndarray:
    """An SB3 model's policy as an ``(S, A)`` table, for a ``Discrete`` observation space.

    Args:
        model: a trained SB3 model.
        env: the environment whose spaces to use (default: the model's own).
        deterministic: one-hot rows of ``predict(..., deterministic=True)``; with
            ``False``, the action probabilities of the model's policy (PPO, A2C; DQN has
            no stochastic policy).

    Returns:
        ``(S, A)`` float64 policy, row ``s`` for observation ``s + space.start``.

    Raises:
        TypeError: on non-``Discrete`` spaces, or ``deterministic=False`` for a model
            without an action distribution (DQN).
        ValueError: if ``predict`` returns actions outside the action space.
    """
    obs_space = (env if env is not None else model).observation_space
    act_space = (env if env is not None else model).action_space
    if not isinstance(obs_space, spaces.Discrete) or not isinstance(act_space, spaces.Discrete):
        raise TypeError(
            "sb3_policy_table needs Discrete observation and action spaces, got "
            f"{obs_space!r} and {act_space!r}"
        )
    S, A = int(obs_space.n), int(act_space.n)
    obs = np.arange(S, dtype=np.int64) + int(obs_space.start)
    if deterministic:
        actions, _ = model.predict(obs, deterministic=True)
        actions = np.asarray(actions, dtype=np.int64).reshape(S) - int(act_space.start)
        if actions.min() < 0 or actions.max() >= A:  # a negative column would wrap silently
            raise ValueError(
                f"model.predict returned actions outside [0, {A}) (after the space's start): {actions}"
            )
        pi = np.zeros((S, A))
        pi[np.arange(S), actions] = 1.0
        return pi
    if not hasattr(getattr(model, "policy", None), "get_distribution"):
        raise TypeError(
            f"{type(model).__name__} has no stochastic policy (policy.get_distribution): "
            "use deterministic=True"
        )
    import torch

    with torch.no_grad():
        tensor, _ = model.policy.obs_to_tensor(obs)
        probs = model.policy.get_distribution(tensor).distribution.probs.cpu().numpy()
    probs = np.asarray(probs, dtype=np.float64).reshape(S, A)
    return probs / probs.sum(axis=1, keepdims=True)
