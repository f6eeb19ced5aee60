"""Gain design: dynamics bounds, the theorem's inequalities (26), (35), (47), the design rule
and the Lyapunov checks.

Depends on :mod:`ismo.model` and :mod:`ismo.observers`.
"""
