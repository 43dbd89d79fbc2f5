"""Trajectory optimization: refine a plan into a timed trajectory; optimization planners.

Modules (docs/refine.md has the whole story):

- :mod:`.refine`: the ``Refiner`` protocol, :class:`~.refine.CasadiRefiner`,
  :class:`~.refine.RefineResult`, ``available()``;
- :mod:`.nlp`: the NLP of one mode sequence, built once per sequence shape (CasADi);
- :mod:`.casadi_model`: the closed-form chains and the roll as CasADi expressions;
- :mod:`.timing`: the plan time-parametrised under the motion limits (the fallback);
- :mod:`.checks`: independent checks and metrics of a trajectory;
- :mod:`.objective`: the objective's weights and presets;
- :mod:`.segments`: a plan as a mode sequence;
- :mod:`.sequences`, :mod:`.minlp`, :mod:`.rounding`, :mod:`.planners`, :mod:`.specs`: the
  ``sequence-nlp`` and ``minlp`` planners;
- :mod:`.serialize`: the "vfopt.trajectory/1" JSON.

Importing this package imports neither CasADi nor any of these modules.
"""
