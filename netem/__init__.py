"""The delay/jitter emulator that sits between the operator and the robot Zenoh networks."""
