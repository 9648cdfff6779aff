"""The names a vehicle's ULog flight log is read by: the topics and fields the vehicle writes
(:mod:`sitl.logger.topics`) and the ground station reads back (:mod:`gcs_tools.logs.ulog_reader`).

PX4's topic and field names where PX4 has the quantity; ``bicopter_*`` for the rest.
"""

LOCAL_POSITION, ATTITUDE, ANGULAR_VELOCITY = "vehicle_local_position", "vehicle_attitude", "vehicle_angular_velocity"
SENSOR_COMBINED, GLOBAL_POSITION = "sensor_combined", "vehicle_global_position"
SETPOINT, STATUS, BATTERY, ACTUATOR_OUTPUTS = ("vehicle_local_position_setpoint", "vehicle_status", "battery_status",
                                               "actuator_outputs")
TRUTH, ESTIMATE, CONTROL = "bicopter_truth", "bicopter_estimate", "bicopter_control"
STATE_FIELDS = ("x", "vx", "y", "vy", "z", "vz", "roll", "rollspeed", "pitch", "pitchspeed", "yaw", "yawspeed")
"""The 12 states' field names in the ``bicopter_*`` topics (the layout's order: NED [m, m/s], ZYX Euler [rad,
rad/s])."""
ARMING_STATE_STANDBY, ARMING_STATE_ARMED = 1, 2
"""PX4's ``vehicle_status.arming_state`` values."""
