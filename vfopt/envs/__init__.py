"""The VF hand as a Gymnasium environment, and the paper's controllers as policies over it.

- :mod:`~vfopt.envs.actions`: the actions (the paper's slides and rolls) and their motions;
- :mod:`~vfopt.envs.perception`: the measurement of each step (rendered camera or a motion-capture stand-in);
- :mod:`~vfopt.envs.problems`: which problem an episode solves;
- :mod:`~vfopt.envs.reward`: the reward;
- :mod:`~vfopt.envs.faults`: the simulator's fault sets by name;
- :mod:`~vfopt.envs.hand_env`: :class:`VFHandEnv`;
- :mod:`~vfopt.envs.policies`: IBVS and hybrid choosing among the environment's actions.

:mod:`vfopt.gym` registers the environment's ids; this package needs ``gymnasium``
(``pip install 'vfopt[gym]'``), imported only by :mod:`~vfopt.envs.hand_env`.
"""
