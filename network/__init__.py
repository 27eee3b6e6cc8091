"""The ground floor of etc-fleet: mission clock, digraph schedules and their theory, the sample
packet format, the zenoh session configuration and the topology gate.

It imports neither ``etc_agent`` nor ``sitl_vehicle``.
"""
