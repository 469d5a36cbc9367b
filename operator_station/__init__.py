"""Operator station: input sources, retargeting, video jitter buffer, viewer."""
