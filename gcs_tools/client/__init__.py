"""The ground station's side of a vehicle: the UDP link, the session (state, commands, parameters,
missions), the pacer."""
