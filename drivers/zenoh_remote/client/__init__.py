"""The robot's side of the wire: the Zenoh transport, the Hardware it makes of a remote bridge, the driver over it."""
