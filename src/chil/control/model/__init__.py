"""The one-ring model: what the controller knows of a ring (line shape, tuning efficiency, gradient range)."""
