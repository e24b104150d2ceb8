"""The wire format of the Zenoh protocol (docs/zenoh_protocol.md): key expressions, framing, fields, messages, the checks every command must pass (safety), errors."""
