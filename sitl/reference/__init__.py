"""What a flight is compared with: the reference trajectories, step characteristics and the paper's
published numbers."""
