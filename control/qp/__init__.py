"""The MPC quadratic programs and their solvers: the sparse stage-ordered QP, the
stage-structured interior-point solver and the OSQP wrapper it hands over to."""
