"""The quadcopter (DJI Matrice 100) landing on a boat: models, the decoupled MPC controller,
its variable-horizon and distributed variants, the hybrid PD baseline, the landing supervisor,
the vehicle command interface, and a closed-loop test simulation."""
