"""Files in and out: frame sources and the random-access frame store, start-point files,
a run's outputs and the ecosystem's formats, figures and kinematics.
"""
