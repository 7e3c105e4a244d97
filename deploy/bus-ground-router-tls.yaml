# zenoh for a ground station that routes for the drones (and between sites), secured: TLS with
# mutual authentication and the swarm's access control (see bus-field-peer-tls.yaml). A router
# forwards what it lets in under its own name, so its access control is what keeps a drone from
# publishing under another's keys for the peers behind it: keep it on.
#
# Copy it next to the certificates of `groundstation keys` (~/.config/sar-swarm/, the relative
# paths below are taken from the file's folder) and put the laptop's mesh address for the
# placeholder 10.42.0.1. Drones connect to it: connect: [tls/10.42.0.1:7447].
mode: router
listen: [tls/10.42.0.1:7447]
multicast_scouting: false
tls:
  ca_certificate: tls/ca.crt
  certificate: tls/gs.crt
  private_key: tls/gs.key
access_control:
  drone_ids: [1, 2, 3]
