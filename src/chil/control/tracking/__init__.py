"""Keeping a programmed bank on target while its temperature drifts."""
