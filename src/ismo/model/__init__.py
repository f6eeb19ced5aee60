"""The robot model: the Pinocchio wrapper, URDF reading, plausibility checks and friction.

Depends only on :mod:`ismo.errors` and :mod:`ismo._validation`.
"""
