"""Bringing up a cold chip: ring identification, the channel plan, the initialisation, the preparation."""
