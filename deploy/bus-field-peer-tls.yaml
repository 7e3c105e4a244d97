# zenoh for a drone (or a ground-station laptop) on the mesh, secured: TLS with mutual
# authentication on every link, and zenoh's access control by certificate name (a drone may
# publish only under its own keys, only the ground station `gs` plans and commands). Use with
# --bus-config, or as the `bus:` section of companion.yaml. deploy/README.md, "TLS and access
# control", says how to make and install the certificates.
#
# 10.42.0.N is a placeholder: put this node's own mesh address (the one its certificate names,
# `groundstation keys cert --node droneN --host 10.42.0.N`); 10.42.0.1 is the ground station.
# It listens on that address only, never on 0.0.0.0, and only TLS links are accepted.
mode: peer
listen: [tls/10.42.0.11:7447]
connect: [tls/10.42.0.1:7447]   # the ground station; gossip introduces the other drones
multicast_scouting: false       # or true with multicast_interface: wlan0 (the mesh's)
lease_ms: 3000                  # a frozen teammate is declared gone after 3 s
tls:
  ca_certificate: /etc/sar/tls/ca.crt
  certificate: /etc/sar/tls/node.crt    # this drone's: common name droneN
  private_key: /etc/sar/tls/node.key    # 0600, the service's user only
access_control:
  drone_ids: [1, 2, 3]          # every drone of the swarm; any other certificate publishes nothing
  # mission_id: paper           # only this mission's keys (default: any mission's)
