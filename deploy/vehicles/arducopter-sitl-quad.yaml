# ArduCopter SITL's default quad (V4.7.0-dev, default copter parameters): the planner's default
# vehicle profile (groundstation plan --vehicle-profile; docs/planning.md, "Energy").
# Currents measured on its SITL (4.6.2, docs/stub.md "Battery"): 28.1 A hover, 28.3 A at 5 m/s,
# 29.9 A climbing at 2 m/s (0.9 A per m/s: 30.4 A at 2.5 m/s), 27.4 A descending at 1 m/s; from
# the 3300 mAh pack that is 10 % every 40 s, about 7 minutes of flight. Climb and landing speeds
# are the copter's default parameters.
name: arducopter-sitl-quad
capacity_mah: 3300.0        # BATT_CAPACITY
reserve_frac: 0.2           # share of the capacity left on landing
hover_current_a: 28.1
cruise_current_a: 28.3      # at cruise_speed_m_s
cruise_speed_m_s: 5.0
climb_current_a: 30.4
climb_speed_m_s: 2.5        # WPNAV_SPEED_UP 250 cm/s
descent_current_a: 27.4
descent_speed_m_s: 1.5      # LAND_SPEED_HIGH 0 = WPNAV_SPEED_DN 150 cm/s
land_speed_m_s: 0.5         # LAND_SPEED 50 cm/s
land_slow_below_m: 10.0     # LAND_ALT_LOW 1000 cm
turn_current_a: null        # turning on the spot: the hover current
