"""A learned policy next to the paper's controllers, on the same environment and the same actions.

Run from the repository root (needs the ``learn`` extra: ``pip install -e '.[learn]'``)::

    .venv/bin/python experiments/learn.py                          # PPO, 80k steps, then 30 fresh problems
    .venv/bin/python experiments/learn.py --timesteps 20000 --eval 5 # a quick look
    .venv/bin/python experiments/learn.py --orientation same         # position-only problems

1. Trains stable-baselines3's PPO (``MultiInputPolicy``, default hyperparameters but the
   rollout length, an entropy bonus for the 37 actions, observations and rewards
   normalised by ``VecNormalize``) on ``vfopt/VFHand-v0`` for ``--timesteps`` steps: ``--envs``
   copies of the environment stepped in this one process, each episode a problem drawn
   from ``--train`` random feasible problems (seed ``--train-seed``), the default faults,
   the motion-capture stand-in perception, ``mocap`` (fast: the rendered camera costs 4 ms a step).
2. Evaluates the trained policy (deterministic), hybrid and IBVS
   (:class:`vfopt.envs.policies.ControllerPolicy`: the controllers choosing among the same
   actions) on ``--eval`` fresh random problems (seed ``--eval-seed``; any pair also in the
   training set is left out of it), each problem with the same episode seed for the three.
3. Prints reach rate, accuracy (final position error), switches, time, path and steps
   (means over the reached episodes), how the others ended, and the wall times; with
   ``--out DIR`` writes every episode to ``DIR/learn.json`` and the trained model to
   ``DIR/ppo.zip`` (its observation scaling to ``DIR/vecnormalize.pkl``).

Torch runs on the CPU with one thread (the machine is shared). Seeded: PPO's seed is
``--seed``; a rerun gives the same problems and, up to torch's CPU arithmetic, the same
numbers. The script measures and prints; it asserts nothing.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from collections import Counter
from dataclasses import asdict
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:  # run as a script from anywhere, without installing
    sys.path.insert(0, str(REPO))

from vfopt.problem import Problem  # noqa: E402

try:  # the gym extra; without it main() says so in one line (exit 2), as for the learn extra
    from vfopt.envs.evaluate import Episode, run_episode, summarize
    from vfopt.envs.hand_env import VFHandEnv
    from vfopt.envs.policies import ControllerPolicy
    from vfopt.envs.problems import RandomProblems
except ImportError:
    pass

NORMALISED = ["encoders", "object_to_goal"]
"""The observation entries VecNormalize scales (the flags and the friction stay 0/1)."""


def env_for(problems: list[Problem], args: argparse.Namespace) -> VFHandEnv:
    return VFHandEnv(problems, perception=args.perception, faults=args.faults, max_steps=args.max_steps)


def fresh_problems(args: argparse.Namespace) -> tuple[list[Problem], list[Problem]]:
    """The training set, and the evaluation set without any (start, goal) pair of the training set."""
    train = RandomProblems(args.train, args.train_seed, args.orientation).problems()
    seen = {(p.start, p.goal) for p in train}
    evaluation = [p for p in RandomProblems(args.eval + len(seen), args.eval_seed, args.orientation).problems()
                  if (p.start, p.goal) not in seen][: args.eval]
    return train, evaluation


def train(train_set: list[Problem], args: argparse.Namespace) -> tuple[Any, Any, float]:
    """PPO on ``--envs`` environments in this process; (model, VecNormalize, wall seconds)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    torch.set_num_threads(1)
    venv = DummyVecEnv([lambda: env_for(train_set, args) for _ in range(args.envs)])
    venv.seed(args.seed)
    normalised = VecNormalize(venv, norm_obs=True, norm_reward=True, norm_obs_keys=NORMALISED)
    model = PPO("MultiInputPolicy", normalised, n_steps=args.rollout, batch_size=256, ent_coef=0.01,
                seed=args.seed, device="cpu", verbose=0)
    started = time.perf_counter()
    model.learn(total_timesteps=args.timesteps)
    normalised.training = False
    return model, normalised, time.perf_counter() - started


def evaluate(evaluation: list[Problem], model: Any, normalised: Any,
             args: argparse.Namespace) -> tuple[dict[str, list[Episode]], dict[str, float]]:
    env = env_for(evaluation, args)

    def ppo(obs: dict[str, Any]) -> int:
        action, _ = model.predict(normalised.normalize_obs(obs), deterministic=True)
        return int(action)

    policies: dict[str, Any] = {"ppo": ppo, "hybrid": ControllerPolicy("hybrid"), "ibvs": ControllerPolicy("ibvs")}
    episodes: dict[str, list[Episode]] = {}
    seconds: dict[str, float] = {}
    for name, policy in policies.items():
        started = time.perf_counter()
        episodes[name] = [run_episode(env, policy, seed=args.eval_seed * 1000 + i, case=i + 1)
                          for i in range(len(evaluation))]
        seconds[name] = time.perf_counter() - started
    return episodes, seconds


def goal_distance_m(problem: Problem) -> float:
    """How far the object starts from the goal (the believed model's pose, on the first chain that closes)."""
    from vfopt.execution import goal_pose

    mode = problem.model.feasible_modes(problem.start)[0]
    return problem.model.configuration(problem.start, mode).object.distance_to(goal_pose(problem))


def table(episodes: dict[str, list[Episode]]) -> str:
    def fmt(x: float, digits: int = 2) -> str:
        return "n/a" if math.isnan(x) else f"{x:.{digits}f}"

    lines = [f"{'policy':8} {'reached':>9} {'rate':>6} {'error cm':>9} {'switches':>9} {'time s':>7} {'path cm':>8} "
             f"{'steps':>6} | {'all: end cm':>11} {'reward':>7}  other endings"]
    for name, runs in episodes.items():
        s = summarize(runs)
        others = Counter(e.status for e in runs if not e.reached)
        ending = ", ".join(f"{status} {n}" for status, n in others.most_common()) or "-"
        end_cm = statistics.fmean(e.metrics.position_error_m * 100 for e in runs)
        reward = statistics.fmean(e.reward for e in runs)
        lines.append(f"{name:8} {s.reached:4d} / {s.episodes:<2d} {fmt(s.reach_rate * 100, 0):>5}% "
                     f"{fmt(s.error_cm, 3):>9} {fmt(s.switches, 1):>9} {fmt(s.time_s, 1):>7} {fmt(s.path_cm, 1):>8} "
                     f"{fmt(s.steps, 1):>6} | {end_cm:11.2f} {reward:7.2f}  {ending}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from vfopt.commands.options import ArgumentParser, Integer, OutputPath

    parser = ArgumentParser(prog="learn.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--timesteps", type=Integer(1), default=80_000,
                        help="PPO's budget in env steps (default 80000)")
    parser.add_argument("--envs", type=Integer(1), default=4, help="environments stepped together (default 4)")
    parser.add_argument("--rollout", type=Integer(1), default=512, help="PPO's n_steps per environment (default 512)")
    parser.add_argument("--train", type=Integer(1), default=300, help="random training problems (default 300)")
    parser.add_argument("--train-seed", type=Integer(0), default=1, help="their seed (default 1)")
    parser.add_argument("--eval", type=Integer(1), default=30, help="fresh evaluation problems (default 30)")
    parser.add_argument("--eval-seed", type=Integer(0), default=2026, help="their seed (default 2026)")
    parser.add_argument("--orientation", choices=("different", "same"), default="different",
                        help="goal label different from the start's (rolls needed; default) or the same")
    parser.add_argument("--perception", choices=("mocap", "camera"), default="mocap")
    parser.add_argument("--faults", default="default", help="the simulator's fault set (default 'default')")
    parser.add_argument("--max-steps", type=Integer(1), default=100, help="episode step cap (default 100)")
    parser.add_argument("--seed", type=Integer(0), default=0, help="PPO's seed (default 0)")
    parser.add_argument("--out", type=OutputPath(directory=True, what="directory"),
                        help="write every episode to OUT/learn.json (schema vfopt.experiment/1), the model to "
                        "OUT/ppo.zip")
    args = parser.parse_args(argv)
    from vfopt.commands.options import require_extra

    require_extra("learn.py", (("gymnasium", "learn"), ("stable_baselines3", "learn"), ("torch", "learn")))
    began = time.perf_counter()
    train_set, evaluation = fresh_problems(args)
    print(f"PPO on vfopt/VFHand-v0: {args.timesteps} steps, {args.envs} envs, {len(train_set)} training problems "
          f"(seed {args.train_seed}), {args.orientation} orientation, {args.faults} faults, {args.perception}")
    model, normalised, train_s = train(train_set, args)
    print(f"trained in {train_s:.0f} s ({args.timesteps / train_s:.0f} steps/s)")
    episodes, seconds = evaluate(evaluation, model, normalised, args)
    start_cm = statistics.fmean(goal_distance_m(p) * 100 for p in evaluation)
    print(f"\n{len(evaluation)} fresh problems (seed {args.eval_seed}; the object starts {start_cm:.1f} cm from the "
          f"goal on average), max {args.max_steps} steps; means over the reached episodes, then over all\n")
    print(table(episodes))
    print("\nevaluation wall time: " + ", ".join(f"{name} {s:.0f} s" for name, s in seconds.items()))
    print(f"total {time.perf_counter() - began:.0f} s")
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        rows = {name: [{**asdict(e), "metrics": asdict(e.metrics)} for e in runs] for name, runs in episodes.items()}
        model.save(out / "ppo.zip")
        normalised.save(str(out / "vecnormalize.pkl"))
        from vfopt.schemas import experiment_json, write_json_file

        runs = [{"policy": name, **episode} for name, episodes_of in rows.items() for episode in episodes_of]
        write_json_file(str(out / "learn.json"), experiment_json("learn", args, runs, train_s=train_s))
    return 0


if __name__ == "__main__":
    from vfopt.cli import run_script

    raise SystemExit(run_script(main))
