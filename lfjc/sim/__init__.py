"""Simulation layer: the one closed-loop sample and everything that runs it."""
