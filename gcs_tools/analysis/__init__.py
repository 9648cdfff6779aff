"""What a flight record says: tracking scores, plots, comparisons."""
