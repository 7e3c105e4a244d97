# Field configuration of one drone's companion (read with `companion --config`).
# Flags given on the command line override these values; `--set key=value` overrides both.
sysid: 1                                   # the autopilot's MAVLink system id (unique per drone)
link: /dev/ttyAMA0,921600                  # TELEM2 of the flight controller (see README.md)
log_dir: /var/log/sar                      # flight log drone<N>.jsonl and drone<N>.tlog
signing_key_file: /etc/sar/mavlink.key     # 64 hex digits, the same key on the autopilot
wait_for_start: true                       # take off only on the ground station's start command
control_rate_hz: 20
state_rate_hz: 10
ready_timeout_s: 120                       # real ArduCopter needs ~40 s for its EKF
max_control_retakes: 3
link_lost_exit_s: 120
bus:                                       # zenoh: peers find each other on the mesh interface
  mode: peer
  listen: [tcp/0.0.0.0:7447]
  multicast_scouting: true
  multicast_interface: wlan0
mission: {}                                # overrides of the mission logic's parameters
