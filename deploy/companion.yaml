# Field configuration of one drone's companion (read with `companion --config`).
# Flags given on the command line override these values; `--set key=value` overrides both.
sysid: 1                                   # the autopilot's MAVLink system id (unique per drone)
link: /dev/ttyAMA0,921600                  # TELEM2 of the flight controller (see README.md)
log_dir: /var/log/sar                      # flight log drone<N>.jsonl and drone<N>.tlog
signing_key_file: /etc/sar/mavlink.key     # 64 hex digits, the same key on the autopilot
node_key_file: /etc/sar/node.key           # droneN_x25519.key (groundstation keys add-drone N)
wait_for_start: true                       # take off only on the ground station's start command
control_rate_hz: 20
state_rate_hz: 10
ready_timeout_s: 120                       # real ArduCopter needs ~40 s for its EKF
max_control_retakes: 3                     # retakes of the failsafe hold our own stall caused
                                           # (px4-params.txt: COM_OBL_RC_ACT 5); a pilot's mode
                                           # is never fought: `groundstation resume` gives it back
envelope:                                  # the velocity envelope the controller saturates in;
  max_horizontal_m_s: 8.0                  # keep it inside the autopilot's own limits (PX4
  max_up_m_s: 2.5                          # MPC_XY_VEL_MAX, MPC_Z_VEL_MAX_UP/DN; ArduCopter
  max_down_m_s: 1.5                        # WPNAV_SPEED, WPNAV_SPEED_UP/DN)
  max_yaw_rate_rad_s: 1.0
link_lost_exit_s: 120
bus:                                       # zenoh: peers find each other on the mesh interface
  mode: peer
  listen: [tcp/0.0.0.0:7447]
  multicast_scouting: true
  multicast_interface: wlan0
mission: {}                                # overrides of the mission logic's parameters
