# The same quad with a 10 Ah pack (for instance 4S 10000 mAh): ArduCopter SITL's default copter
# with BATT_CAPACITY 10000. The currents are the default quad's: a heavier pack draws more on a
# real airframe; measure hover and cruise on yours and put them here.
name: quad-10ah
capacity_mah: 10000.0       # BATT_CAPACITY / BAT1_CAPACITY
reserve_frac: 0.2
hover_current_a: 28.1
cruise_current_a: 28.3
cruise_speed_m_s: 5.0
climb_current_a: 30.4
climb_speed_m_s: 2.5
descent_current_a: 27.4
descent_speed_m_s: 1.5
land_speed_m_s: 0.5
land_slow_below_m: 10.0
