"""The 3D view on Rerun: the scene a flight becomes, and the viewer (replayed or live)."""
