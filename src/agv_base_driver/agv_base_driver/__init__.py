"""Serial bridge to the AGV motor/servo controller with a CRC-checked protocol and a firmware simulator."""
