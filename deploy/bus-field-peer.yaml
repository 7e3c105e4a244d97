# zenoh for a drone or a ground-station laptop on the same mesh/LAN: peers scout by multicast
# on the mesh interface and connect directly (no router needed). Use with --bus-config.
mode: peer
listen: [tcp/0.0.0.0:7447]
multicast_scouting: true
multicast_interface: wlan0
lease_ms: 3000          # a frozen teammate is declared gone after 3 s
