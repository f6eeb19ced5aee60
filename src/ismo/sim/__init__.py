"""Simulation: the RK4 plant, the paper's scenarios, sensor models, the MuJoCo plant and
sensorless admittance control.

Depends on :mod:`ismo.model`, :mod:`ismo.observers` and :mod:`ismo.design`.
"""
