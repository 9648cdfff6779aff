"""The vehicle's own flight log, as PX4's logger keeps it: ULog files written by the vehicle, and their store."""
