"""Prescient's laboratory: what composes the stations (the teleop CLI, the demo, the loopback launcher,
the benches, the experiments and the report). It may import everything; nothing imports it."""
