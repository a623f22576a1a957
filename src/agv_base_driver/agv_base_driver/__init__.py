"""Serial bridge to the AGV motor/servo controller: CRC-checked protocol, firmware simulator."""
