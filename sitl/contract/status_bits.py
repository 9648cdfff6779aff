"""Every status bit a tick reports, in one place: the vehicle's contact state, command faults, saturation.

A tick returns their OR (:func:`sitl.sim.tick.closed_loop_step`); ACTUATOR_OUTPUT_STATUS carries the
saturation bits to the ground station in its ``actuator[8]``.
"""

FLAG_LANDED = 1
"""On the ground (resting, or touched down softly)."""
FLAG_CRASHED = 2
"""Hard or tilted touchdown, or a diverged state: the motors are off for good."""
SAT_ROTOR_SPEED = 4
"""A rotor's thrust was clipped to its speed range."""
SAT_TILT_ANGLE = 8
"""A tilt servo was clipped to its angle range."""
SAT_TILT_RATE = 16
"""A tilt servo was clipped to its rate."""
SATURATED = SAT_ROTOR_SPEED | SAT_TILT_ANGLE | SAT_TILT_RATE
FLAG_COMMAND_FAULT = 32
"""The control law produced a non-finite command; zero thrust was applied instead."""
