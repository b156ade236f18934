"""One strategy per autopilot family (ArduPlane first)."""
