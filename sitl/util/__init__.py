"""Shared utilities of the vehicle and the ground station (pure Python): console arguments and tables,
retry timers, fault logs."""
