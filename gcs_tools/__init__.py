"""Ground-station tools for bicopter-sitl: fly scripted missions, log telemetry, score and plot it."""
