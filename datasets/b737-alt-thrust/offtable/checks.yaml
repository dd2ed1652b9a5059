# Convergence of the off-table integrations of b737-alt-thrust (step/2).
max_time_change_halving_min: {climb-300kcas_m078: 1.179e-09, climb-260kcas_m070: 2.36e-10,
  climb-35000kg: 4.0e-12, climb-65000kg: 1.644e-09, descent-42000kg: 2.4e-11, descent-58000kg: 4.3e-11,
  descent-280kcas_m078: 7.0e-11}
