"""The project's face: a browser viewer (`swarm-view`), MCAP recording and replay, video export.

Everything here is an observer (DESIGN.md rule 1): it reads ground truth, the robots' LCDs
and their telemetry, and it never publishes anything a robot senses.  It may press keys and
send admin operations, as `swarm-ctl` does.
"""
