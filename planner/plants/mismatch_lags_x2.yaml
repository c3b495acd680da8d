# Model-mismatch plant (planner.plant.Plant) for the mismatch sweep (README, 'Model mismatch sweep'): the lagged
# plant (lags, rate limit, 20 ms dead time, noise) with both actuator lags doubled. The planner keeps planning
# on the nominal reference car on gravel. SI units; changed keys only.

base: lagged
steer_tau_s: 0.2               # [s] steering first-order lag (lagged: 0.1)
slip_tau_s: 0.1                # [s] rear-slip first-order lag (lagged: 0.05)
