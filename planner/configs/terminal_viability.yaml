# The default settings with the terminal-viability terms on: the best setting
# found on uturn / mixed_circuit / sbmp_circuit. Only what differs from
# default.yaml: the w_term_* weights, terminal_envelope_share,
# terminal_lookahead_s and a larger node budget.
base: default

timing:
  max_expansions: 1200           # [-] N_timeout (default 600)

terminal:
  w_term_beta_m_per_rad2: 100.0    # [m/rad^2]
  w_term_r_m_per_radps2: 200.0     # [m/(rad/s)^2]
  w_term_course_m_per_rad2: 200.0  # [m/rad^2]
  w_term_overspeed_m_per_mps2: 20.0  # [m/(m/s)^2]
  terminal_envelope_share: 0.7     # [-]
  terminal_lookahead_s: 1.5        # [s]
