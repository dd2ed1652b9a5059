# Convergence of the ISA-deviation held-out climbs of b737-alt-thrust (step/2).
max_time_change_halving_min: {climb-isa_plus15: 7.45e-10, climb-isa_minus15: 3.45e-10}
temperature_truth: {corner_k: 7.0, lapse_per_k: 0.0075, max_reduction: 0.4, form: 'T_max(dT)
    = T_max,ISA(M, Hp) (1 - clip(lapse (dT - corner), 0, 0.4)); idle (descent) thrust
    unchanged; fuel flow openap''s FuelFlow.at_thrust of that thrust'}
