"""A learned centroid for observations too rich to count: a classifier ``pi_theta(a | obs)``
fitted to demonstrations, and a reward wrapper for any callable ``reward(obs, action)``.

The MCE and BIRL centroids (``thr: centroid MCE``, ``thr: centroid BIRL``) are functions
of the expert's policy alone: ``log pi_E(a|s)`` and ``log(pi_E(a|s) / max_a' pi_E(a'|s))``.
The estimators of the paper replace ``pi_E`` by counts ``N(s, a) / N(s)``;
:class:`LearnedCentroid` replaces it by a neural classifier trained by cross-entropy
(the maximum-likelihood estimate of the policy within the network's class, early stopped
on a held-out split), and clips it from below at ``pi_min`` exactly as the estimators do:

* MCE: ``log max(pi_min, pi_theta(a | obs))``;
* BIRL: ``log(max(pi_min, pi_theta(a | obs)) / max_a' max(pi_min, pi_theta(a' | obs)))``.

**This is an extension beyond the paper's tabular theorems.** What carries over: on a
tabular environment with a one-hot encoding of the state and no hidden layer the
classifier's maximum-likelihood fit *is* the empirical frequency ``N(s, a) / N(s)`` on
visited states, so the learned reward converges to the count-based estimate (a test
checks it). What is not guaranteed: the sample-complexity bounds (``thr: sample MCE``,
``thr: sample BIRL``) do not apply to a network; on observations never demonstrated the
classifier extrapolates instead of giving the estimators' ``log pi_min`` to unvisited
states (there is no notion of support); early stopping and the network's smoothness
bias the estimate; and the reward is the centroid of the feasible set only insofar as
``pi_theta`` is the expert's policy and the observation is a Markov state.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from centroid_gym._checks import check_action, check_choice, check_int, check_positive, check_real, describe
from centroid_gym.data import Demonstrations, _as_index_array

__all__ = [
    "LearnedCentroid",
    "LearnedCentroidReward",
    "ObservationDataset",
    "collect_observations",
    "termination_penalty",
]

#: ``reward(obs, action)``: ``obs (n, d)`` and ``action (n,)`` give ``(n,)`` rewards.
RewardFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


# -- observation datasets ----------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ObservationDataset:
    """Expert trajectories with their raw observations, stored flat like
    :class:`~centroid_gym.Demonstrations` (episode ``i`` is rows
    ``episode_starts[i]:episode_starts[i+1]``)."""

    observations: np.ndarray
    """``(T, d)`` float64, the observation each action was taken at."""
    actions: np.ndarray
    """``(T,)`` int64, the action taken, in ``[0, n_actions)``."""
    episode_starts: np.ndarray
    """``(E+1,)`` int64 offsets: first 0, last ``T``."""
    final_observations: np.ndarray
    """``(E, d)`` float64, the observation each episode ended at (it took no action)."""
    terminated: np.ndarray
    """``(E,)`` bool, whether each episode ended by termination (else truncation)."""
    n_actions: int
    """Number of actions ``A``."""

    def __post_init__(self) -> None:
        obs = _as_obs_array(self.observations, "observations").copy()
        if obs.ndim != 2 or not np.all(np.isfinite(obs)):
            raise ValueError(f"observations must be a finite (T, d) array, got {describe(obs)}")
        actions = _as_index_array(self.actions, name="actions")
        starts = _as_index_array(self.episode_starts, name="episode_starts")
        n_actions = check_int(self.n_actions, name="n_actions", minimum=1)
        T, d = obs.shape
        if actions.size != T:
            raise ValueError(f"actions must have one entry per observation ({T}), got {actions.size}")
        if T and (actions.min() < 0 or actions.max() >= n_actions):
            raise ValueError(
                f"actions must lie in [0, {n_actions}), got values in [{actions.min()}, {actions.max()}]"
            )
        if starts.size < 1 or starts[0] != 0 or starts[-1] != T or np.any(np.diff(starts) < 0):
            raise ValueError(f"episode_starts must run non-decreasing from 0 to {T}, got {describe(starts)}")
        E = starts.size - 1
        final = _as_obs_array(self.final_observations, "final_observations").copy()
        if final.size == 0 and E == 0:
            final = final.reshape(0, d)
        if final.shape != (E, d) or not np.all(np.isfinite(final)):  # no reshape: (d, E) is not (E, d)
            raise ValueError(
                f"final_observations must be a finite ({E}, {d}) array (one row per episode), got "
                f"{describe(final)}"
            )
        terminated = np.asarray(self.terminated)
        if terminated.shape != (E,) or terminated.dtype != np.bool_:
            raise ValueError(f"terminated must be a bool array of shape ({E},), got {describe(terminated)}")
        for name, arr in (
            ("observations", obs),
            ("final_observations", final),
            ("terminated", terminated.copy()),
        ):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "actions", actions)
        object.__setattr__(self, "episode_starts", starts)
        object.__setattr__(self, "n_actions", n_actions)

    def __len__(self) -> int:
        """The number of episodes ``E``."""
        return self.episode_starts.size - 1

    @property
    def n_transitions(self) -> int:
        """The number of transitions ``T``."""
        return self.actions.size

    def discretize(
        self,
        to_state: Callable[[np.ndarray], np.ndarray],
        n_states: int,
        *,
        terminal_state: int | None = None,
    ) -> Demonstrations:
        """Tabular :class:`~centroid_gym.Demonstrations` of these trajectories.

        Args:
            to_state: batched ``(n, d) -> (n,)`` state indices (for instance
                ``DiscretizeObservation.index``).
            n_states: the number of states ``S``.
            terminal_state: optional state given to the final observation of every
                terminated episode (``DiscretizeObservation.terminal_index``).
        """
        states = np.asarray(to_state(self.observations), dtype=np.int64).reshape(-1)
        finals = np.asarray(to_state(self.final_observations), dtype=np.int64).reshape(-1)
        if terminal_state is not None:
            finals = np.where(self.terminated, int(terminal_state), finals)
        return Demonstrations(
            states=states,
            actions=self.actions,
            episode_starts=self.episode_starts,
            n_states=n_states,
            n_actions=self.n_actions,
            final_states=finals,
            terminated=np.array(self.terminated),
        )


def collect_observations(
    env: gym.Env, policy: Any, *, n_episodes: int, seed: int = 0, horizon: int | None = None
) -> tuple[ObservationDataset, np.ndarray]:
    """Play ``policy`` for ``n_episodes`` episodes of ``env`` and keep the raw observations.

    Args:
        env: an environment with a ``Box`` observation and ``Discrete`` action space.
        policy: a callable ``policy(obs) -> action`` or a Stable-Baselines3 model
            (``predict(obs, deterministic=True)``).
        n_episodes: >= 1. The first episode resets with ``seed``; the others continue the
            environment's random stream.
        seed: the seed of the first reset.
        horizon: optional maximum number of steps per episode (then truncated).

    Returns:
        ``(dataset, returns)``: an :class:`ObservationDataset` and the ``(E,)``
        undiscounted returns of the environment's own reward.
    """
    n_episodes = check_int(n_episodes, name="n_episodes", minimum=1)
    seed = check_int(seed, name="seed", minimum=0)
    if horizon is not None:
        horizon = check_int(horizon, name="horizon", minimum=1)
    if not isinstance(env.action_space, spaces.Discrete):
        raise TypeError(f"env.action_space must be Discrete, got {env.action_space!r}")
    a0, A = int(env.action_space.start), int(env.action_space.n)
    if callable(getattr(policy, "predict", None)):
        model = policy

        def policy(obs: Any) -> Any:
            return model.predict(obs, deterministic=True)[0]
    elif not callable(policy):
        raise TypeError(f"policy must be a callable obs -> action or an SB3 model, got {describe(policy)}")
    obs_list, act_list, starts, finals, terms, rets = [], [], [0], [], [], []
    for episode in range(n_episodes):
        obs, _ = env.reset(seed=seed if episode == 0 else None)
        total, t, terminated = 0.0, 0, False
        while horizon is None or t < horizon:
            raw = np.asarray(policy(obs))
            if raw.size != 1 or raw.dtype.kind not in "iu":  # 1.7 would be action 1, True action 1
                raise TypeError(f"policy must return one integer action, got {describe(raw)}")
            action = int(raw.reshape(()))
            if not a0 <= action < a0 + A:
                raise ValueError(f"policy returned the action {action}, outside [{a0}, {a0 + A})")
            obs_list.append(np.asarray(obs, dtype=np.float64).ravel())
            act_list.append(action - a0)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            t += 1
            if terminated or truncated:
                break
        starts.append(len(act_list))
        finals.append(np.asarray(obs, dtype=np.float64).ravel())
        terms.append(bool(terminated))
        rets.append(total)
    d = finals[0].size
    data = ObservationDataset(
        observations=np.array(obs_list).reshape(-1, d),
        actions=np.array(act_list, dtype=np.int64),
        episode_starts=np.array(starts, dtype=np.int64),
        final_observations=np.array(finals),
        terminated=np.array(terms, dtype=bool),
        n_actions=A,
    )
    return data, np.array(rets)


# -- the learned centroid ----------------------------------------------------------------
def _as_obs_array(obs: Any, name: str = "obs") -> np.ndarray:
    """``obs`` as a float64 array; complex values and non-numbers are refused (a cast
    would drop the imaginary part, or fail with numpy's message)."""
    check_real(obs, name=name)
    try:
        arr = np.asarray(obs)
        check_real(arr, name=name)  # a list of complex numbers
        if arr.dtype.kind not in "biuf":  # text, objects: numpy would parse "1.0" as 1.0
            raise TypeError(f"{name} must be an array of numbers, got {describe(obs)}")
        return arr.astype(np.float64, copy=False)
    except (TypeError, ValueError) as exc:
        if str(exc).startswith(f"{name} must"):
            raise
        raise TypeError(f"{name} must be an array of numbers, got {describe(obs)}") from None


class LearnedCentroid:
    """The MCE or BIRL centroid with the expert's policy learned by a classifier
    ``pi_theta(a | obs)`` (an extension beyond the paper's tabular theorems: see the
    module docstring for what is and is not guaranteed).

    Options are set here, :meth:`fit` learns from ``(obs, action)`` arrays, learned
    values end in ``_`` (scikit-learn style). The network is an MLP with ReLU hidden
    layers on standardised inputs (``hidden=()`` gives a linear softmax model), trained
    by Adam (the update of ``torch.optim.Adam``) on the cross-entropy in shuffled
    mini-batches; after each epoch the loss on a held-out split (``val_fraction`` of the
    rows, drawn at random) is measured and the parameters of the best epoch are kept;
    training stops after ``patience`` epochs without improvement. The same seed and data give the same bytes.

    Args:
        model: ``"mce"`` or ``"birl"``.
        pi_min: the clipping threshold in ``(0, 1]``, as in
            :func:`~centroid_gym.estimate_centroid`.
        hidden: widths of the hidden layers.
        max_epochs: at most this many passes over the training split.
        patience: epochs without a better validation loss before stopping.
        val_fraction: held-out fraction in ``[0, 1)``; 0 trains on everything for
            ``max_epochs`` epochs (no early stopping).
        batch_size: mini-batch size.
        learning_rate: Adam's step size.
        weight_decay: Adam's L2 penalty.
        seed: seeds the initialisation, the split and the shuffling (the global torch
            and numpy random states are left untouched).
        n_threads: torch threads during ``fit`` and prediction (restored afterwards);
            1 by default, the right choice for small networks on shared cores.

    Attributes (after :meth:`fit`):
        policy_: the fitted ``torch.nn.Module`` mapping standardised observations to
            logits (use :meth:`predict_proba` for probabilities).
        n_features_, n_actions_: input dimension ``d`` and number of actions ``A``.
        mean_, scale_: ``(d,)`` the standardisation of the inputs.
        n_epochs_: epochs run; best_epoch_: the epoch kept (1-based).
        train_loss_, val_loss_: per-epoch mean cross-entropy (``val_loss_`` empty
            without a held-out split).
    """

    def __init__(
        self,
        *,
        model: str = "mce",
        pi_min: float = 1e-6,
        hidden: Sequence[int] = (64, 64),
        max_epochs: int = 200,
        patience: int = 10,
        val_fraction: float = 0.2,
        batch_size: int = 256,
        learning_rate: float = 1e-3,
        weight_decay: float = 0.0,
        seed: int = 0,
        n_threads: int | None = 1,
    ) -> None:
        self.model = check_choice(model, ("mce", "birl"), name="model")
        pi_min = check_positive(pi_min, name="pi_min")
        if pi_min > 1.0:
            raise ValueError(f"pi_min must lie in (0, 1], got {pi_min!r}")
        self.pi_min = pi_min
        if isinstance(hidden, int | str) or not all(
            isinstance(h, int | np.integer) and not isinstance(h, bool) and h >= 1 for h in hidden
        ):
            raise TypeError(f"hidden must be a sequence of ints >= 1, got {describe(hidden)}")
        self.hidden = tuple(int(h) for h in hidden)
        self.max_epochs = check_int(max_epochs, name="max_epochs", minimum=1)
        self.patience = check_int(patience, name="patience", minimum=1)
        if (
            isinstance(val_fraction, bool)
            or not isinstance(val_fraction, int | float)
            or not 0 <= val_fraction < 1
        ):
            raise ValueError(f"val_fraction must be a number in [0, 1), got {val_fraction!r}")
        self.val_fraction = float(val_fraction)
        self.batch_size = check_int(batch_size, name="batch_size", minimum=1)
        self.learning_rate = check_positive(learning_rate, name="learning_rate")
        if (
            isinstance(weight_decay, bool)
            or not isinstance(weight_decay, int | float)
            or not 0 <= weight_decay < math.inf
        ):
            raise ValueError(f"weight_decay must be a finite number >= 0, got {weight_decay!r}")
        self.weight_decay = float(weight_decay)
        self.seed = check_int(seed, name="seed", minimum=0)
        self.n_threads = None if n_threads is None else check_int(n_threads, name="n_threads", minimum=1)

    # -- fitting ---------------------------------------------------------------------
    def fit(self, obs: Any, actions: Any, *, n_actions: int | None = None) -> LearnedCentroid:
        """Fit ``pi_theta`` to the expert's ``(obs, action)`` pairs.

        Args:
            obs: ``(T, d)`` finite observations (one row per step).
            actions: ``(T,)`` int actions in ``[0, A)``.
            n_actions: ``A``; default ``max(actions) + 1`` (pass it when an action was
                never demonstrated).

        Returns:
            ``self``.

        Raises:
            ValueError, TypeError: on arrays of the wrong shape, NaN or infinite
                observations, a column whose mean or spread overflows float64 (or whose
                standardised values overflow the network's float32), actions out of
                range, or too few rows for the split.
        """
        import torch

        X = _as_obs_array(obs)
        if X.ndim != 2 or X.shape[0] < 1 or X.shape[1] < 1:
            raise ValueError(f"obs must be a (T, d) array with T, d >= 1, got {describe(X)}")
        if not np.all(np.isfinite(X)):
            t, i = np.argwhere(~np.isfinite(X))[0]
            raise ValueError(f"obs must be finite, got {X[t, i]} at row {t}, column {i}")
        y = _as_index_array(actions, name="actions")
        T, d = X.shape
        if y.size != T:
            raise ValueError(f"actions must have one entry per row of obs ({T}), got length {y.size}")
        if y.min() < 0:
            raise ValueError(f"actions must be >= 0, got {y.min()}")
        A = int(y.max()) + 1 if n_actions is None else check_int(n_actions, name="n_actions", minimum=1)
        if y.max() >= A:
            raise ValueError(f"actions must lie in [0, {A}), got {y.max()}")
        rng = np.random.default_rng(self.seed)
        order = rng.permutation(T)
        n_val = round(self.val_fraction * T)
        if self.val_fraction > 0 and (n_val < 1 or n_val >= T):
            raise ValueError(
                f"val_fraction={self.val_fraction} leaves {n_val} of {T} rows for validation: need at "
                "least one row in each split (more data, or val_fraction=0)"
            )
        val_idx, train_idx = order[:n_val], order[n_val:]
        with np.errstate(over="ignore", invalid="ignore"):
            mean = X[train_idx].mean(axis=0)
            scale = X[train_idx].std(axis=0)
        bad = ~(np.isfinite(mean) & np.isfinite(scale))
        if bad.any():  # an inf scale would silently drop the feature, an inf mean give NaN
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(
                f"obs column {i} has a mean or spread beyond float64's range (values up to "
                f"{np.abs(X[:, i]).max():g}): rescale the observations"
            )
        scale = np.where(scale > 1e-12, scale, 1.0)
        with np.errstate(over="ignore"):
            _check_float32((X - mean) / scale, what="obs")

        with _threads(self.n_threads), torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.seed)
            net = _mlp(d, self.hidden, A)
            Xt = torch.as_tensor((X - mean) / scale, dtype=torch.float32)
            yt = torch.tensor(np.array(y), dtype=torch.int64)
            opt = _Adam(list(net.parameters()), lr=self.learning_rate, weight_decay=self.weight_decay)
            loss_fn = torch.nn.CrossEntropyLoss()
            best, best_state, best_epoch, stale = math.inf, None, 0, 0
            train_hist, val_hist = [], []
            n_train = train_idx.size
            for epoch in range(1, self.max_epochs + 1):
                perm = train_idx[rng.permutation(n_train)]
                total = 0.0
                net.train()
                for i in range(0, n_train, self.batch_size):
                    batch = torch.as_tensor(perm[i : i + self.batch_size])
                    opt.zero_grad()
                    loss = loss_fn(net(Xt[batch]), yt[batch])
                    loss.backward()
                    opt.step()
                    total += float(loss.detach()) * batch.numel()
                train_hist.append(total / n_train)
                if n_val == 0:
                    best_epoch = epoch
                    continue
                net.eval()
                with torch.no_grad():
                    vidx = torch.as_tensor(val_idx)
                    v = float(loss_fn(net(Xt[vidx]), yt[vidx]))
                val_hist.append(v)
                if v < best - 1e-7:
                    best, best_epoch, stale = v, epoch, 0
                    best_state = {k: t.clone() for k, t in net.state_dict().items()}
                else:
                    stale += 1
                    if stale >= self.patience:
                        break
            if best_state is not None:
                net.load_state_dict(best_state)
            net.eval()
        self.policy_ = net
        self.n_features_, self.n_actions_ = d, A
        self.mean_, self.scale_ = mean, scale
        self.n_epochs_, self.best_epoch_ = len(train_hist), best_epoch
        self.train_loss_, self.val_loss_ = np.array(train_hist), np.array(val_hist)
        return self

    # -- prediction --------------------------------------------------------------------
    def _check_fitted(self) -> None:
        if not hasattr(self, "policy_"):
            raise RuntimeError("LearnedCentroid needs fit() before predicting")

    def _batch(self, obs: Any) -> tuple[np.ndarray, bool]:
        X = _as_obs_array(obs)
        single = X.ndim == 1
        X = X[None] if single else X
        if X.ndim != 2 or X.shape[1] != self.n_features_:
            raise ValueError(
                f"obs must have shape ({self.n_features_},) or (n, {self.n_features_}), "
                f"got shape {np.shape(obs)}"
            )
        if not np.all(np.isfinite(X)):
            bad = X[~np.isfinite(X)][0]
            raise ValueError(f"obs must be finite (not hold NaN or inf), got {bad}")
        return X, single

    def log_policy(self, obs: Any) -> np.ndarray:
        """``log pi_theta(a | obs)``: ``(n, A)`` for ``obs: (n, d)``, ``(A,)`` for ``(d,)``.

        Raises:
            ValueError: on an observation so far from the training data that the
                float32 network cannot evaluate it (its standardised value, or the
                logits, overflow float32), naming the row.
        """
        import torch

        self._check_fitted()
        X, single = self._batch(obs)
        with np.errstate(over="ignore"):
            Z = (X - self.mean_) / self.scale_
        _check_float32(Z, what="obs")
        with _threads(self.n_threads), torch.no_grad():
            logits = self.policy_(torch.as_tensor(Z, dtype=torch.float32)).double()
            out = torch.log_softmax(logits, dim=1).numpy()
        if not np.all(np.isfinite(out)):
            t = int(np.flatnonzero(~np.isfinite(out).all(axis=1))[0])
            raise ValueError(
                f"obs row {t} is too far from the training data for the float32 network: its "
                "logits overflow (the policy, and every reward, would be NaN)"
            )
        return out[0] if single else out

    def predict_proba(self, obs: Any) -> np.ndarray:
        """``pi_theta(a | obs)``: ``(n, A)`` (or ``(A,)``), rows summing to 1."""
        return np.exp(self.log_policy(obs))

    def predict(self, obs: Any) -> Any:
        """The most likely action (behavioural cloning): an int, or ``(n,)`` int64."""
        act = np.argmax(self.log_policy(obs), axis=-1).astype(np.int64)
        return int(act) if act.ndim == 0 else act

    def reward_table(self, obs: Any) -> np.ndarray:
        """The centroid reward of every action: ``(n, A)`` (or ``(A,)``), every entry in
        ``[log pi_min, 0]``.

        MCE: ``log max(pi_min, pi_theta)``; BIRL: that minus its maximum over actions.
        """
        clipped = np.maximum(self.log_policy(obs), math.log(self.pi_min))
        if self.model == "birl":
            clipped = clipped - clipped.max(axis=-1, keepdims=True)
        return clipped

    def reward(self, obs: Any, action: Any) -> Any:
        """The centroid reward of ``(obs, action)``: batched ``obs (n, d)``, ``action (n,)``
        give ``(n,)``; one ``(d,)`` observation and an int action give a float."""
        table = self.reward_table(obs)
        a = np.asarray(action)
        if not np.issubdtype(a.dtype, np.integer):
            raise TypeError(f"action must be integer, got {describe(action)}")
        if table.ndim == 1:
            if a.shape != ():
                raise ValueError(f"action must be a scalar for one observation, got shape {a.shape}")
            if not 0 <= int(a) < self.n_actions_:  # a negative index would read another action
                raise ValueError(f"action must lie in [0, {self.n_actions_}), got {int(a)}")
            return float(table[int(a)])
        if a.shape != (table.shape[0],):
            raise ValueError(f"action must have shape ({table.shape[0]},), got shape {a.shape}")
        if a.size and (a.min() < 0 or a.max() >= self.n_actions_):
            raise ValueError(f"action must lie in [0, {self.n_actions_}), got {a.min()}..{a.max()}")
        return table[np.arange(table.shape[0]), a]

    def __repr__(self) -> str:
        fitted = f", fitted on {self.n_features_} features" if hasattr(self, "policy_") else ""
        return f"LearnedCentroid(model={self.model!r}, pi_min={self.pi_min:g}, hidden={self.hidden}{fitted})"


def _check_float32(Z: np.ndarray, *, what: str) -> None:
    """Refuse standardised inputs that float32 cannot hold (they would become inf, and
    the network's output NaN)."""
    big = ~(np.abs(Z) <= np.finfo(np.float32).max)
    if big.any():
        t, i = np.argwhere(big)[0]
        raise ValueError(
            f"{what} row {t}, column {i} lies beyond the float32 range of the network once "
            f"standardised ({Z[t, i]:g}): the rewards would be NaN"
        )


def _mlp(d: int, hidden: tuple[int, ...], n_out: int) -> Any:
    import torch

    layers: list[Any] = []
    width = d
    for h in hidden:
        layers += [torch.nn.Linear(width, h), torch.nn.ReLU()]
        width = h
    layers.append(torch.nn.Linear(width, n_out))
    return torch.nn.Sequential(*layers)


class _Adam:
    """Adam (Kingma and Ba 2015) with L2 weight decay added to the gradient: the update of
    ``torch.optim.Adam`` (default betas and eps), written out because constructing any
    ``torch.optim`` optimiser imports ``torch._dynamo``, which takes seconds once per
    process, far more than fitting a small classifier."""

    def __init__(self, params: list[Any], *, lr: float, weight_decay: float) -> None:
        import torch

        self.params, self.lr, self.wd = params, lr, weight_decay
        self.betas, self.eps, self.t = (0.9, 0.999), 1e-8, 0
        self.m = [torch.zeros_like(p) for p in params]
        self.v = [torch.zeros_like(p) for p in params]

    def zero_grad(self) -> None:
        for p in self.params:
            p.grad = None

    def step(self) -> None:
        import torch

        self.t += 1
        b1, b2 = self.betas
        step_size = self.lr / (1.0 - b1**self.t)
        root_c2 = math.sqrt(1.0 - b2**self.t)
        with torch.no_grad():
            for p, m, v in zip(self.params, self.m, self.v, strict=True):
                g = p.grad if self.wd == 0.0 else p.grad.add(p, alpha=self.wd)
                m.mul_(b1).add_(g, alpha=1.0 - b1)
                v.mul_(b2).addcmul_(g, g, value=1.0 - b2)
                p.addcdiv_(m, (v.sqrt() / root_c2).add_(self.eps), value=-step_size)


class _threads:
    """Set torch's thread count for a block and restore it after."""

    def __init__(self, n: int | None) -> None:
        self.n, self.before = n, None

    def __enter__(self) -> None:
        import torch

        if self.n is not None:
            self.before = torch.get_num_threads()
            torch.set_num_threads(self.n)

    def __exit__(self, *exc: object) -> None:
        import torch

        if self.before is not None:
            torch.set_num_threads(self.before)


# -- the reward wrapper ------------------------------------------------------------------
def termination_penalty(*, pi_min: float, gamma: float) -> float:
    """``gamma log(pi_min) / (1 - gamma)``: the discounted reward, seen from the
    terminating step, of an absorbing state *outside* the expert's support.

    The library's termination convention gives every terminal state the reward 0. For
    a centroid, whose rewards are all ``<= 0``, that makes ending an episode the best
    thing an agent can do whenever the expert's own actions cost anything (MCE with a
    stochastic expert) and never worse than imitating (BIRL): nothing in the reward asks
    an agent to keep CartPole's pole up. In the paper's infinite-horizon model a termination
    the expert *never* produced is an absorbing state outside its support, where every
    action earns the agnostic ``log pi_min`` (the estimators' value for unvisited
    states) forever. Pass this value as ``termination_reward`` to
    :class:`LearnedCentroidReward` when the demonstrations never terminate (CartPole's
    failures); keep 0 when the expert's own episodes end by termination (MountainCar's
    goal), which is then inside the support. An opt-in departure from the convention,
    applied only to what the expert never showed.
    """
    pi_min = check_positive(pi_min, name="pi_min")
    if pi_min > 1.0:
        raise ValueError(f"pi_min must lie in (0, 1], got {pi_min!r}")
    g = float(gamma)
    if not 0.0 <= g < 1.0:
        raise ValueError(f"gamma must be in [0, 1), got {gamma!r}")
    return g * math.log(pi_min) / (1.0 - g)


class LearnedCentroidReward(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Replace the reward of each step by ``reward(obs, action)``, ``obs`` the observation
    the action was taken at: the sibling of :class:`~centroid_gym.CentroidReward` for
    observations that are not a ``Discrete`` state.

    ``reward`` is any batched callable ``reward(obs (n, d), action (n,)) -> (n,)``: a
    :class:`LearnedCentroid`'s ``reward``, or a tabular centroid looked up through a
    discretisation (``DiscretizeObservation.reward_fn(centroid)`` in ``centroid_envs``).
    As with ``CentroidReward``, the step that terminates earns the reward of its action
    and the terminal observation earns nothing (the termination convention of
    :mod:`centroid_gym.mdp`); the environment's reward is kept in
    ``info["original_reward"]``. Place SB3's ``Monitor`` inside this wrapper to log the
    true return.

    Args:
        env: an environment with a ``Discrete`` action space.
        reward: a :class:`LearnedCentroid` or a batched callable as above.
        termination_reward: added to the reward of every terminating step (default 0,
            the convention); :func:`termination_penalty` gives the value of an absorbing
            state outside the expert's support, for terminations the expert never
            produced.

    Raises:
        TypeError: on a non-``Discrete`` action space or a reward that is not callable.
        ValueError: on a ``termination_reward`` that is not finite.
    """

    def __init__(
        self, env: gym.Env, reward: LearnedCentroid | RewardFn, *, termination_reward: float = 0.0
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, reward=reward, termination_reward=termination_reward)
        gym.Wrapper.__init__(self, env)
        if not isinstance(env.action_space, spaces.Discrete):
            raise TypeError(f"LearnedCentroidReward needs a Discrete action space, got {env.action_space!r}")
        fn = reward.reward if isinstance(reward, LearnedCentroid) else reward
        if not callable(fn):
            raise TypeError(
                f"reward must be a LearnedCentroid or a callable reward(obs, action), got {describe(reward)}"
            )
        if isinstance(termination_reward, bool) or not isinstance(termination_reward, int | float):
            raise TypeError(f"termination_reward must be a number, got {describe(termination_reward)}")
        if not math.isfinite(termination_reward):
            raise ValueError(f"termination_reward must be finite, got {termination_reward!r}")
        self._end = float(termination_reward)
        self._fn = fn
        self._a0 = int(env.action_space.start)
        self._obs: np.ndarray | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        """Reset and remember the first observation."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._obs = np.asarray(obs, dtype=np.float64).reshape(1, -1)
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step and return ``reward(obs, action)`` for the observation the action was taken at."""
        if self._obs is None:
            raise RuntimeError("LearnedCentroidReward.step() called before reset()")
        # Integers only: a float would be truncated to another action, a bool read as 0 or 1.
        a = np.array([check_action(action)], dtype=np.int64) - self._a0
        r = float(np.asarray(self._fn(self._obs, a)).reshape(()))
        if not math.isfinite(r):  # never hand an agent a NaN or infinite reward
            raise ValueError(
                f"reward(obs, action) returned {r} for action {int(a[0]) + self._a0} at obs "
                f"{self._obs[0].tolist()}"
            )
        obs, original, terminated, truncated, info = self.env.step(action)
        info["original_reward"] = original
        self._obs = np.asarray(obs, dtype=np.float64).reshape(1, -1)
        return obs, r + self._end if terminated else r, terminated, truncated, info
