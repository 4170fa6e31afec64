"""Every programming method, by its registry name; each holds its hyperparameters only."""
