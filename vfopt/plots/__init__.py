"""Figures: a plan (Fig. 4 style, the hand view), a refined trajectory, execution runs (Fig. 5).

========================  ==========================================================
module                    figures
========================  ==========================================================
:mod:`.plan`              :func:`plot_finger_space`, :func:`plot_hand`
:mod:`.trajectory`        ``plot_angles`` (angles over time, mode bands), ``plot_refined_hand``
:mod:`.run`               ``plot_runs`` (object paths, Fig. 5), ``write_video`` (camera GIF)
========================  ==========================================================
"""

from vfopt.plots.plan import plot_finger_space, plot_hand

__all__ = ["plot_finger_space", "plot_hand"]
