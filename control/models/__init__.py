"""Vehicle models for the landing MPC: linear (continuous and ZOH-discretized)
and nonlinear versions for simulation."""
from .linear import (LinearModel, RelativeReduction, block_diag_models, c2d_zoh, numerical_jacobians,
                     reduce_model, relative_reduction, rk4_step)
from .quadboat import (BoatParams, QuadParams, SineHeave, boat_nonlinear, quad12_continuous,
                       quad_nonlinear, quad_vertical_continuous, quadboat_horizontal_continuous,
                       quadboat_horizontal_reduced, quadboat_reduction)
from .fixedwing import (FixedWingParams, UGVParams, fixedwing_nonlinear, fixedwing_vertical_ltv,
                        fw_ugv_horizontal_continuous, fw_ugv_horizontal_reduced, fw_ugv_reduction,
                        ugv_nonlinear)

__all__ = [n for n in dir() if not n.startswith("_")]
