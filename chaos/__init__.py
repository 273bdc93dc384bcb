"""Chaos harness: faults on real processes and real networks, timed by an observer."""
