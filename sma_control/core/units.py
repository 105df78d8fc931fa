"""
Unit constants shared by every layer (the controller, identification, the simulated wire).

A constant lives here once; ``sma_hw`` imports it from here (never the other
way round).  The conversions between newtons/amperes and a model's own units
are the model's (``sma_control.core.model``).
"""

#: newtons per gram-force (standard gravity 9.80665 m/s^2): the paper quotes forces in gf
GRAM_FORCE = 9.80665e-3

__all__ = ['GRAM_FORCE']
