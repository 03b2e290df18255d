# The quadrotor of the paper's Table I (from its reference [31]).
# Values the table gives: mass, arm length, inertia, lift and drag factors.
# Values the table leaves out were chosen here; the reason is beside each.
mass_kg: 1.25                  # Table I, m
arm_length_m: 0.5              # Table I, l (distance between rotor and centre)
inertia_kg_m2: [8.1e-3, 8.1e-3, 14.2e-3]   # Table I, Jxx, Jyy, Jzz (the table prints N m s^-2)
lift_factor_n_s2: 54.2e-6      # Table I, k_l: rotor thrust = k_l w^2 (hover 238 rad/s, 3.07 N a rotor)
drag_factor_n_m_s2: 1.1e-6     # Table I, k_d: rotor reaction torque = k_d w^2
rotor_configuration: x         # chosen: quad-X, PX4's and ArduPilot's default frame
thrust_to_weight: 2.0          # chosen: 24.5 N in all, w_max = 336 rad/s; hover thrust 0.5 = PX4's MPC_THR_HOVER default
rotor_speed_min_rad_s: 60.0    # chosen: idle when armed, 3.9 % of max thrust
motor_time_constant_s: 0.02    # chosen: typical 10-inch propulsion, well inside the 4.7 rad/s altitude loop
landing_gear_height_m: 0.15    # chosen: centre of mass 0.15 m above the skids
k_w_n_s_m: 0.21                # from the paper's 15 deg mean pitch at 15.4 m/s (science.md): m g tan(15 deg) / 15.4
max_tilt_deg: 35.0             # chosen: leaves margin over the 15 deg wind lean
