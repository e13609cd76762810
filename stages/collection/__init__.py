"""Data collection (paper §V-A): one trial plans a heuristic preshape and Eq. 5 on the true mesh,
then executes it with the episode engine (:mod:`stages.episode`), exactly as ``execute`` would."""
