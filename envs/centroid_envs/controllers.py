"""Known good controllers for classic control: experts without a training run.

Each is a function ``controller(obs) -> action`` of the raw observation (batched: an
``(n, d)`` array gives ``(n,)`` actions), usable as the policy of
:func:`centroid_gym.collect` or :func:`centroid_gym.learned.collect_observations`.
Measured when they were written (10 episodes; Acrobot 5): CartPole 500 (the time limit)
on the stock physics and with a pole twice as long and three times as heavy;
MountainCar about -120 on the stock physics; Acrobot about -100. The classic-control
benchmark reports the first two in their targets.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from centroid_gym._checks import check_int, describe

__all__ = ["acrobot_controller", "cartpole_controller", "mountain_car_controller", "noisy"]

#: Linear feedback gains on ``(x, x_dot, theta, theta_dot)``: push right when the pole
#: leans or falls right, with a little centring of the cart.
CARTPOLE_GAINS = np.array([0.5, 1.0, 10.0, 2.0])


def _batch(obs: Any, d: int, name: str) -> tuple[np.ndarray, bool]:
    arr = np.asarray(obs, dtype=np.float64)
    single = arr.ndim == 1
    arr = arr[None] if single else arr
    if arr.ndim != 2 or arr.shape[1] != d:
        raise ValueError(f"{name} needs observations of shape ({d},) or (n, {d}), got shape {np.shape(obs)}")
    return arr, single


def _out(actions: np.ndarray, single: bool) -> Any:
    actions = actions.astype(np.int64)
    return int(actions[0]) if single else actions


def cartpole_controller(obs: Any) -> Any:
    """CartPole: push right (1) when ``CARTPOLE_GAINS @ obs > 0``, else left (0)."""
    arr, single = _batch(obs, 4, "cartpole_controller")
    return _out(arr @ CARTPOLE_GAINS > 0, single)


def mountain_car_controller(obs: Any) -> Any:
    """MountainCar: push in the direction of the velocity (2 right, 0 left), which pumps
    energy into the swing until the car climbs the right hill."""
    arr, single = _batch(obs, 2, "mountain_car_controller")
    return _out(np.where(arr[:, 1] >= 0, 2, 0), single)


def acrobot_controller(obs: Any) -> Any:
    """Acrobot: torque against the first joint's angular velocity (0 = -1 when it is
    positive, 2 = +1 otherwise), an energy-pumping swing."""
    arr, single = _batch(obs, 6, "acrobot_controller")
    return _out(np.where(arr[:, 4] > 0, 0, 2), single)


def noisy(controller: Any, n_actions: int, epsilon: float, *, seed: int) -> Any:
    """``controller`` with probability ``1 - epsilon``, a uniform action otherwise: a
    stochastic expert whose support covers more than the controller's own path.

    The noise comes from ``numpy.random.default_rng(seed)`` (one draw per call).
    """
    if not callable(controller):
        msg = f"controller must be a callable controller(obs) -> action, got {describe(controller)}"
        raise TypeError(msg)
    if isinstance(epsilon, bool) or not isinstance(epsilon, int | float | np.integer | np.floating):
        raise TypeError(f"epsilon must be a number in [0, 1], got {describe(epsilon)}")
    if not 0.0 <= float(epsilon) <= 1.0:
        raise ValueError(f"epsilon must be in [0, 1], got {epsilon!r}")
    n_actions = check_int(n_actions, name="n_actions", minimum=1)  # 2.7 is not truncated to 2
    seed = check_int(seed, name="seed", minimum=0)
    rng = np.random.default_rng(seed)

    def act(obs: Any) -> Any:
        action = controller(obs)
        if np.ndim(action) == 0:
            return int(rng.integers(n_actions)) if rng.random() < epsilon else action
        explore = rng.random(np.shape(action)) < epsilon
        return np.where(explore, rng.integers(n_actions, size=np.shape(action)), action).astype(np.int64)

    return act
