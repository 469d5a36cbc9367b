"""Code common to the operator and robot stations: channels, wire messages, keys, clocks, delay profiles."""

__version__ = "0.1.0"
