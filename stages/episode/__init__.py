"""The episode engine: one execution of a grasp plan in the simulated world (paper §IV-C, §V-D).

``execute`` (a run folder's plan, learned or baseline) and ``collect`` (heuristic preshape and
Eq. 5 on the true mesh) both run their plans here, so a training label is exactly what
``execute`` would do with that plan.

- :mod:`~stages.episode.scene`: the scene rebuild (the object settled on the table);
- :mod:`~stages.episode.engine`: approach, tare, close, squeeze, h_c gate, lift, hold, judge;
- :mod:`~stages.episode.contacts`: which robot links touch the object;
- :mod:`~stages.episode.judge`: the lift-and-judge rule;
- :mod:`~stages.episode.pictures`: pictures of an episode.
"""
