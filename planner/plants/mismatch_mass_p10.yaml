# Model-mismatch plant (planner.plant.Plant) for the mismatch sweep (README, 'Model mismatch sweep'): the lagged
# plant (lags, rate limit, 20 ms dead time, noise) with the true car's mass +10 % (1423.4 kg). The planner keeps
# planning on the nominal reference car on gravel. SI units; changed keys only.

base: lagged
# truth car (path relative to this file): the reference car with mass_kg = 1423.4 [kg]
vehicle: truth/reference_car_mass_p10.yaml
