"""Perception: event-camera emulation, event I/O, calibration and detection."""
