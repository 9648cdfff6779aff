"""bicopter-sitl: a tilt-rotor bicopter model, its LQR/LQG autopilot and the shared closed loop."""

__version__ = "0.1.0"
