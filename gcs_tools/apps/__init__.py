"""The console programs: bicopter-gcs, bicopter-demo, bicopter-soak."""
