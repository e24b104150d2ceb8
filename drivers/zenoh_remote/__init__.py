"""Zenoh remote-robot backend: the wire protocol between the stack and a robot bridge."""
