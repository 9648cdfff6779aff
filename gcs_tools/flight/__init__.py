"""Scripted flights: plans from files and trajectories, and flying them."""
