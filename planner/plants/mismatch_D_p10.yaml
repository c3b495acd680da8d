# Model-mismatch plant (planner.plant.Plant) for the mismatch sweep (README, 'Model mismatch sweep'): the lagged
# plant (lags, rate limit, 20 ms dead time, noise) with the true surface's peak friction D at +10 % of gravel's
# 0.6 (0.66). The planner keeps planning on the nominal reference car on gravel. SI units; changed keys only.

base: lagged
surface: truth/gravel_D_p10.yaml   # truth surface: gravel with D = 0.66 [-] (path relative to this file)
