"""The geometry floor: signed distances, rigid transforms and time profiles shared by planning,
models, control, sim and the episode engine. Imports nothing else of ``stages``."""
