# Model-mismatch plant (planner.plant.Plant) for the mismatch sweep (README, 'Model mismatch sweep'): the lagged
# plant (lags, rate limit, 20 ms dead time, noise) with the true car's yaw inertia +15 % (1488.1 kg m^2). The
# planner keeps planning on the nominal reference car on gravel. SI units; changed keys only.

base: lagged
# truth car (path relative to this file): the reference car with yaw_inertia_kgm2 = 1488.1 [kg m^2]
vehicle: truth/reference_car_inertia_p15.yaml
