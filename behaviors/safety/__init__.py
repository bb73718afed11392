"""The safety layer: an eternal guard above the task (emergency stop, contact force limit,
speed and separation monitoring)."""
