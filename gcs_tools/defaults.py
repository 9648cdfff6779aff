"""The ground station's defaults that more than one command states, in a module that imports nothing (so
that a parser states them without loading numpy or Rerun, and no module imports the CLI for them)."""

DEFAULT_CONNECT = "udpin:0.0.0.0:14550"
"""Where a PX4-style vehicle sends its ground-station traffic (QGroundControl's port)."""
VIEW_WEB_PORT = 9090
VIEW_GRPC_PORT = 9876
VIEW_TRAIL_S = 30.0
VIEW_LIVE_WINDOW_S = 20.0
"""`bicopter-gcs view`'s defaults: web page and data ports, the trail's length, the live plots' window [s]."""
