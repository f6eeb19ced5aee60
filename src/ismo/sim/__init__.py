"""Simulation: RK4 plant, scenarios, sensors, the MuJoCo plant, admittance control.

Depends on :mod:`ismo.model`, :mod:`ismo.observers` and :mod:`ismo.design`.
"""
