"""Sensors: what the aircraft measures of the world. Only their outputs reach
the tracker and the controllers."""
