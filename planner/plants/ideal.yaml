# The ideal plant (planner.plant.Plant): the car the planner plans for,
# driven exactly as planned. No actuator lag, no dead time, no rate limit, no
# measurement noise; the truth is the nominal car on the nominal surface. With
# it, `python -m planner drive` executes each plan as it is (perfect
# actuation, no tracking controller), exactly as without --plant.
# SI units; the unit of each key is in its name. Every key but vehicle and
# surface is required in a file without 'base:'.

vehicle: reference_car         # truth the plant integrates: shipped name or .yaml path (relative to this file)
surface: gravel                # truth the plant integrates: shipped name or .yaml path (relative to this file)
steer_tau_s: 0.0               # [s] steering first-order lag time constant (0 = none)
steer_rate_max_radps: 0.0      # [rad/s] largest steering rate (0 = no limit)
slip_tau_s: 0.0                # [s] rear-slip first-order lag time constant (0 = none)
dead_time_s: 0.0               # [s] both inputs act this long after they are commanded
noise_sigma:                   # standard deviations of the measurement noise (Gaussian, per state)
  x_m: 0.0                     # [m]
  y_m: 0.0                     # [m]
  psi_rad: 0.0                 # [rad]
  v_mps: 0.0                   # [m/s]
  beta_rad: 0.0                # [rad]
  yaw_rate_radps: 0.0          # [rad/s]
noise_seed: 0                  # [-] seed of numpy.random.default_rng for the noise
