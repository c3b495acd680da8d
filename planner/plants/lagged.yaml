# A realistic plant (planner.plant.Plant): the nominal car and surface, with
# lagged, rate-limited, delayed actuators and noisy measurements. The drive
# then tracks each plan with the LQR of planner.tracking.
# SI units; the unit of each key is in its name. Changed keys only.

base: ideal
steer_tau_s: 0.1               # [s] steering first-order lag
steer_rate_max_radps: 3.0      # [rad/s] steering rate limit
slip_tau_s: 0.05               # [s] rear-slip first-order lag
dead_time_s: 0.02              # [s] on both inputs (one control step)
noise_sigma:
  x_m: 0.02                    # [m]
  y_m: 0.02                    # [m]
  psi_rad: 0.003490658503988659     # [rad] 0.2 deg
  v_mps: 0.05                  # [m/s]
  beta_rad: 0.008726646259971648    # [rad] 0.5 deg
  yaw_rate_radps: 0.008726646259971648  # [rad/s] 0.5 deg/s
noise_seed: 20                 # [-]
