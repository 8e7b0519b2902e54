"""The peer side: imitation's MCE IRL and AIRL on exported problems (the peers venv).

    .venv-peers/bin/python benchmarks/peers/peer_side.py JOBS.json RECORDS.json

Runs in a venv of its own (imitation 1.0.1 pins gymnasium 0.29 and stable-baselines3
2.2.1) and imports only numpy, torch, imitation, seals and stable-baselines3, none of
them at import time: :func:`load_problem` (numpy alone) is what the project's tests
check against the exporter. Each job names a problem file (see ``exchange.py``) and a
method; each writes its reward ``(S,)`` (and AIRL's policy table ``(S, A)``) to the
job's ``out`` file, and the record of every job (wall time, steps, final gap) goes to
``RECORDS.json``.

imitation 1.0.1's ``MCEIRL._train_step`` calls ``mce_occupancy_measures(env,
reward=..., discount=self.discount)``, which computes its policy with
``mce_partition_fh(env, reward=reward)``: the discount is not passed on, so every step
plans the *undiscounted* soft-optimal policy while the occupancy it is compared with is
discounted. :class:`DiscountedMCEIRL` is imitation's own training step with that one
call changed (the discounted policy handed to ``mce_occupancy_measures``); the
installed package is left as it is.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

#: Arrays a problem file holds (the exporter writes exactly these).
PROBLEM_KEYS = (
    "name",
    "seed",
    "P",
    "initial",
    "gamma",
    "horizon",
    "terminal",
    "state_occupancy",
    "states",
    "actions",
    "episode_starts",
    "final_states",
    "terminated",
)


def load_problem(path: str | Path) -> dict[str, Any]:
    """The problem file at ``path`` as plain Python and numpy values (no pickle)."""
    with np.load(path, allow_pickle=False) as z:
        missing = [k for k in PROBLEM_KEYS if k not in z.files]
        if missing:
            raise ValueError(f"problem file {path} lacks {', '.join(missing)}")
        out = {k: z[k] for k in PROBLEM_KEYS}
    out["name"] = str(out["name"])
    out["seed"] = int(out["seed"])
    out["gamma"] = float(out["gamma"])
    out["horizon"] = int(out["horizon"])
    return out


def make_env(problem: dict[str, Any]) -> Any:
    """seals' ``TabularModelPOMDP`` of the problem: its dense ``P``, its start, a
    fixed horizon ``H``, one-hot observations, and a zero reward (a peer never sees the
    true one)."""
    from seals.base_envs import TabularModelPOMDP

    S = problem["P"].shape[0]
    return TabularModelPOMDP(
        transition_matrix=problem["P"],
        observation_matrix=np.eye(S, dtype=np.float32),
        reward_matrix=np.zeros(S),
        horizon=problem["horizon"],
        initial_state_dist=problem["initial"],
    )


def _discounted_mce_class() -> type:
    from imitation.algorithms import mce_irl

    class DiscountedMCEIRL(mce_irl.MCEIRL):
        """imitation's ``MCEIRL`` whose training step plans with its discount."""

        def _train_step(self, obs_mat: Any) -> tuple[np.ndarray, np.ndarray]:
            # imitation 1.0.1's MCEIRL._train_step, unchanged but for the marked line.
            import torch as th

            self.optimizer.zero_grad()
            predicted_r = mce_irl.squeeze_r(self.reward_net(obs_mat, None, None, None))
            predicted_r_np = predicted_r.detach().cpu().numpy()
            _, visitations = mce_irl.mce_occupancy_measures(
                self.env,
                # The one change: the soft-optimal policy of the *discounted* problem.
                pi=mce_irl.mce_partition_fh(self.env, reward=predicted_r_np, discount=self.discount)[2],
                discount=self.discount,
            )
            weights_th = th.as_tensor(
                visitations - self.demo_state_om, dtype=self.reward_net.dtype, device=self.reward_net.device
            )
            loss = th.dot(weights_th, predicted_r)
            loss.backward()
            self.optimizer.step()
            return predicted_r_np, visitations

    return DiscountedMCEIRL


def run_mce(job: dict[str, Any], problem: dict[str, Any]) -> dict[str, Any]:
    """imitation's MCE IRL from the expert's state occupancy; a state-only tabular reward
    (a linear reward net on one-hot observations)."""
    import torch as th
    from imitation.algorithms import mce_irl
    from imitation.rewards.reward_nets import BasicRewardNet

    th.manual_seed(job["seed"])
    env = make_env(problem)
    t0 = time.perf_counter()
    net = BasicRewardNet(
        env.observation_space,
        env.action_space,
        hid_sizes=[],
        use_action=False,
        use_next_state=False,
        use_done=False,
    )
    cls = _discounted_mce_class() if job["patched"] else mce_irl.MCEIRL
    algo = cls(
        problem["state_occupancy"],
        env,
        net,
        rng=np.random.default_rng(job["seed"]),
        optimizer_kwargs={"lr": job["lr"]},
        discount=problem["gamma"],
        linf_eps=job["linf_eps"],
        grad_l2_eps=job["grad_l2_eps"],
        log_interval=None,
    )
    # Count the steps train() takes (it does not say) by wrapping the bound method.
    steps = {"n": 0}
    inner = algo._train_step

    def counted(obs_mat: Any) -> Any:
        steps["n"] += 1
        return inner(obs_mat)

    algo._train_step = counted
    visitations = algo.train(max_iter=job["max_iter"])
    obs = th.as_tensor(env.observation_matrix, dtype=net.dtype)
    with th.no_grad():
        reward = mce_irl.squeeze_r(net(obs, None, None, None)).cpu().numpy().astype(np.float64)
    seconds = time.perf_counter() - t0
    # The gap of the last step (the one train() stopped on), by imitation's own measure.
    gap = float(np.max(np.abs(problem["state_occupancy"] - visitations)))
    # The same gap for the discounted soft-optimal policy of the learned reward (untimed):
    # what the expert's occupancy is matched against when the discount is honoured.
    pi = mce_irl.mce_partition_fh(env, reward=reward, discount=problem["gamma"])[2]
    _, occ = mce_irl.mce_occupancy_measures(env, pi=pi, discount=problem["gamma"])
    np.savez(job["out"], reward=reward)
    return {
        "seconds": seconds,
        "iterations": steps["n"],
        "linf_gap": gap,
        "discounted_gap": float(np.max(np.abs(problem["state_occupancy"] - occ))),
        "reached_tol": bool(gap <= job["linf_eps"]),
        "stopped_early": bool(steps["n"] < job["max_iter"]),
    }


def _trajectories(problem: dict[str, Any]) -> list[Any]:
    """The demonstrations as imitation's ``Trajectory`` objects with one-hot observations,
    each of length ``H`` as in the fixed-horizon environment: an episode that terminated
    earlier stays in its final (absorbing) state, with uniformly drawn actions."""
    from imitation.data.types import Trajectory

    S, A = problem["P"].shape[:2]
    H = problem["horizon"]
    eye = np.eye(S, dtype=np.float32)
    rng = np.random.default_rng([problem["seed"], 7])
    starts = problem["episode_starts"]
    out = []
    for e in range(starts.size - 1):
        s = problem["states"][starts[e] : starts[e + 1]]
        a = problem["actions"][starts[e] : starts[e + 1]]
        final = int(problem["final_states"][e])
        if final < 0:
            raise ValueError("the demonstrations lack their final states")
        L = s.size
        if L < H:
            if not problem["terminated"][e]:
                raise ValueError(f"episode {e} is shorter than the horizon ({L} < {H}) and did not terminate")
            s = np.concatenate([s, np.full(H - L, final)])
            a = np.concatenate([a, rng.integers(A, size=H - L)])
        obs = eye[np.concatenate([s, [final]])]
        out.append(Trajectory(obs=obs, acts=a.astype(np.int64), infos=None, terminal=True))
    return out


def run_airl(job: dict[str, Any], problem: dict[str, Any]) -> dict[str, Any]:
    """imitation's AIRL with SB3 PPO, a state-only shaped reward net, a fixed budget of
    environment steps. Returns the base reward ``g(s)`` on every state and PPO's action
    probabilities on every state."""
    import tempfile

    import torch as th
    from imitation.algorithms.adversarial.airl import AIRL
    from imitation.rewards.reward_nets import BasicShapedRewardNet
    from imitation.util.logger import configure
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    seed = job["seed"]
    th.manual_seed(seed)
    gamma = problem["gamma"]
    venv = DummyVecEnv([lambda: make_env(problem) for _ in range(job["n_envs"])])
    venv.seed(seed)
    trajs = _trajectories(problem)
    logs = tempfile.mkdtemp(prefix="airl-")
    t0 = time.perf_counter()
    learner = PPO(
        "MlpPolicy",
        venv,
        n_steps=job["ppo_n_steps"],
        batch_size=job["ppo_batch_size"],
        learning_rate=job["ppo_learning_rate"],
        ent_coef=job["ppo_ent_coef"],
        gamma=gamma,
        seed=seed,
        verbose=0,
    )
    net = BasicShapedRewardNet(
        venv.observation_space,
        venv.action_space,
        use_action=False,
        use_next_state=False,
        discount_factor=gamma,
    )
    trainer = AIRL(
        demonstrations=trajs,
        demo_batch_size=job["demo_batch_size"],
        gen_replay_buffer_capacity=job["gen_replay_buffer_capacity"],
        n_disc_updates_per_round=job["n_disc_updates_per_round"],
        venv=venv,
        gen_algo=learner,
        reward_net=net,
        allow_variable_horizon=False,
        log_dir=logs,
        custom_logger=configure(folder=logs, format_strs=[]),  # no tables on stdout
    )
    trainer.train(job["total_timesteps"])
    seconds = time.perf_counter() - t0
    S = problem["P"].shape[0]
    obs = np.eye(S, dtype=np.float32)
    base = trainer.reward_test  # AIRL's unshaped reward g(s)
    reward = base.predict(obs, np.zeros(S, dtype=np.int64), obs, np.zeros(S, dtype=bool)).astype(np.float64)
    with th.no_grad():
        obs_t = th.as_tensor(obs, device=learner.policy.device)
        probs = learner.policy.get_distribution(obs_t).distribution.probs.cpu().numpy().astype(np.float64)
    np.savez(job["out"], reward=reward, policy=probs)
    return {"seconds": seconds, "timesteps": int(learner.num_timesteps)}


def versions() -> dict[str, str]:
    import importlib.metadata as m

    return {
        n: m.version(n) for n in ("imitation", "seals", "stable-baselines3", "gymnasium", "torch", "numpy")
    }


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print("usage: peer_side.py JOBS.json RECORDS.json", file=sys.stderr)
        return 2
    import torch as th

    th.set_num_threads(1)  # small nets on a shared machine: one thread is faster
    jobs = json.loads(Path(argv[0]).read_text())["jobs"]
    records = []
    runners = {"imitation-mce": run_mce, "imitation-mce-as-shipped": run_mce, "imitation-airl": run_airl}
    for i, job in enumerate(jobs, 1):
        problem = load_problem(job["problem"])
        rec = runners[job["method"]](job, problem)
        records.append(job | rec)
        print(
            f"[{i}/{len(jobs)}] {job['id']}: {rec['seconds']:.1f} s"
            + (f", {rec['iterations']} steps, gap {rec['linf_gap']:.2g}" if "iterations" in rec else ""),
            flush=True,
        )
    tmp = Path(argv[1]).with_suffix(".tmp")
    tmp.write_text(json.dumps({"versions": versions(), "records": records}, indent=1))
    tmp.replace(argv[1])
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
