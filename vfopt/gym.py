"""Gymnasium ids for the VF hand: ``import vfopt.gym`` registers them (``pip install 'vfopt[gym]'``).

========================  ======================================================================
id                        action space
========================  ======================================================================
vfopt/VFHand-v0           ``Discrete``: measure, the four slides by each step size, two re-seats,
                          two rolls (:func:`vfopt.envs.actions.discrete_actions`)
vfopt/VFHandContinuous-v0 ``Box([-1, 1]^2)``: the mode and the position finger's target relative
                          to its angle (:func:`vfopt.envs.actions.continuous_action`)
vfopt/VFHandPeriod-v0     VFHand-v0's ``Discrete`` actions, one 1/30 s control period per step
                          (``period=True``): the chosen action's motion advanced by one period
========================  ======================================================================

All take the keyword arguments of :class:`vfopt.envs.hand_env.VFHandEnv`::

    import gymnasium
    import vfopt.gym

    env = gymnasium.make("vfopt/VFHand-v0", problems="problems/fig5.toml", faults="default")
    obs, info = env.reset(seed=0)

docs/gym.md has the spaces, the reward, the seeding and an example loop.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from vfopt.envs.hand_env import VFHandEnv
from vfopt.envs.policies import ControllerPolicy
from vfopt.envs.problems import RandomProblems
from vfopt.envs.reward import RewardWeights

DISCRETE_ID = "vfopt/VFHand-v0"
CONTINUOUS_ID = "vfopt/VFHandContinuous-v0"
PERIOD_ID = "vfopt/VFHandPeriod-v0"
ENTRY_POINT = "vfopt.envs.hand_env:VFHandEnv"

__all__ = ["CONTINUOUS_ID", "DISCRETE_ID", "PERIOD_ID", "ControllerPolicy", "RandomProblems", "RewardWeights",
           "VFHandEnv"]

for _id, _kwargs in ((DISCRETE_ID, {}), (CONTINUOUS_ID, {"continuous": True}), (PERIOD_ID, {"period": True})):
    if _id not in registry:  # importing twice (or reloading) registers once
        register(id=_id, entry_point=ENTRY_POINT, kwargs=_kwargs)
