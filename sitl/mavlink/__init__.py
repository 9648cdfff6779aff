"""The vehicle's MAVLink 2 interface: UDP links (link.py) and the services on them (server.py)."""
