"""The paper's two wire models, in the units config/paper_*.yaml give them (core tests)."""
from sma_control.core.model import ModelUnits, TvpModel
from sma_control.core.units import GRAM_FORCE

#: the TVP model, eq. (8): y in gf above the 295 gf preload, u = I^2 in mA^2
TVP = TvpModel(b1=1.64e-4, a1=(-0.9665, -3e-4),
               units=ModelUnits(force_offset=295 * GRAM_FORCE, force_scale=GRAM_FORCE,
                                current_scale=1e-3, input='current_squared'))
#: the linear model, eq. (6): force normalised over 295..1200 gf, current over 0..0.4 A
LINEAR = TvpModel(b1=0.0284, a1=(-0.9656,),
                  units=ModelUnits(force_offset=295 * GRAM_FORCE, force_scale=905 * GRAM_FORCE,
                                   current_scale=0.4))
