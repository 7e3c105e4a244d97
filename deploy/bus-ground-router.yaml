# zenoh for a ground station that bridges sites (a laptop with a 4G uplink, say): it routes
# between the drones' mesh and remote peers. Drones that cannot scout it connect to it:
#   bus: {mode: peer, connect: [tcp/GROUND_IP:7447], ...}
mode: router
listen: [tcp/0.0.0.0:7447]
multicast_scouting: true
multicast_interface: wlan0
