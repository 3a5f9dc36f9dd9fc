"""Linear MPC pieces shared by both vehicles: linear models and ZOH discretization, the
horizontal and vertical MPC, terminal cost and set, constraint tightening, steady-state
target, disturbance observer, spatial safety zone."""
