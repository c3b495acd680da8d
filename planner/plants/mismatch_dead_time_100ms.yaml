# Model-mismatch plant (planner.plant.Plant) for the mismatch sweep (README, 'Model mismatch sweep'): the lagged
# plant (lags, rate limit, 20 ms dead time, noise) with a 100 ms dead time. The planner keeps planning on the
# nominal reference car on gravel. SI units; changed keys only.

base: lagged
dead_time_s: 0.1               # [s] on both inputs, five 0.02 s control steps (lagged: 0.02)
