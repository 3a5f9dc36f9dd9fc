"""The fixed-wing drone (Rascal 110) landing on a car: models, the decoupled MPC controller
with the LTV vertical model, its variable-horizon variant, the hybrid PD baseline and the
landing supervisor."""
