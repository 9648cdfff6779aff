"""The vehicle process: its loop on the wall clock or in lockstep, its signals, its exit."""
