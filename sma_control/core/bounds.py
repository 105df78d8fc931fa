"""
The bounds a controller parameter set must respect, and why (docs/safety.md).

Two kinds.  Physical bounds on what a parameter may say (a force, a scale,
an offset): a value beyond them is a typo or an attack, never a wire.  And
numeric bounds on what the law computes from them over the operating range
(``operating_range.py``): together they make the per-sample arithmetic
finite with many decades to spare, so that an accepted set cannot overflow
and a NaN cannot arise on the operating range.  Outside it (a force sample
far beyond the reference range) the controller's runtime guard takes over.
"""

#: N: no reference limit and no force offset beyond this.  Tens of times the
#: breaking load of the thickest single SMA wire (0.5 mm Flexinol, ~35 N)
#: and of any load cell a wire rig uses: a larger value is not a wire.
FORCE_LIMIT = 1000.0

#: N per model unit, [min, max] of model.force_scale.  1e-6 N (a tenth of a
#: milligram-force) is far below any load cell's resolution; 1e4 N is ten
#: times FORCE_LIMIT (the whole operating range in a tenth of a unit).
FORCE_SCALE_RANGE = (1e-6, 1e4)

#: A: |model.current_offset| at most this, the top of max_current's range
#: (no current command can exceed it, so no sane offset does either).
CURRENT_OFFSET_LIMIT = 10.0

#: A per model unit, [min, max] of model.current_scale: a microampere to ten
#: times the largest max_current.
CURRENT_SCALE_RANGE = (1e-6, 100.0)

#: [min, max] of |model.b1|.  With the scale ranges above a physical wire's
#: b1 stays inside 1e-20 .. 1e20 whatever units it was identified in; the
#: floor keeps kI = (1 - l1)(1 - l2)/b1 far from overflow and b1 away from
#: subnormal numbers (which have lost their precision), the ceiling keeps
#: the gains far from underflow.
B1_RANGE = (1e-30, 1e30)

#: Bound of every |c_i| of model.a1, and of sum |c_i| chi^i over the
#: operating range.  -a1 is the frozen model's pole (|a1| < 1 for a stable
#: wire), so 1e6 leaves room for any extrapolated fit; and the term sum bounds
#: both a1's value and the rounding error of its evaluation (~1e-10), so
#: the pole product l1*l2 in kp = -(a1 + l1 l2)/b1 keeps its meaning.
A1_LIMIT = 1e6

#: Bound of every model-unit value of the per-sample path over the operating
#: range: y, the error e, the input u at the current limits and the
#: feedforward input.  The scale and offset bounds keep y and e below 4e9
#: and u below 4e14 (10 A in microamperes, squared); 1e15 is then the edge
#: of the physical, and products with the gains (<= 1e36) stay below 1e52,
#: far under the float maximum 1.8e308.
MODEL_VALUE_LIMIT = 1e15
