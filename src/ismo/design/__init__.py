"""Gain design: bounds, the inequalities (26), (35), (47), the rule, Lyapunov checks.

Depends on :mod:`ismo.model` and :mod:`ismo.observers`.
"""
