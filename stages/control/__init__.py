"""Hand controllers for making contact (paper §IV-C, Eq. 6) and the closing baselines (§V-B).

Every controller runs at the 100 Hz control rate and answers, once per control step, the hand
joint targets (16,) rad for the next 10 ms from an :class:`~stages.control.base.Observation`
(measured joints and the tactile classifier's flags). :func:`stages.control.loop.run_closing`
steps one on a :class:`stages.sim.world.World`.

- :mod:`~stages.control.closing`: the visual-tactile controller pi (ours);
- :mod:`~stages.control.baselines`: B1 (stall), B2 (tactile stop) and B5 (open loop);
- :mod:`~stages.control.squeeze`: the grasp-force heuristic applied after closing.
"""
