"""Rehearsals with real processes, shared by the integration tests and the benchmarks: a bundled SITL
vehicle or a gate on loopback with a pymavlink ground station (``sitl``), the launcher under faults
(``faults``, with a TCP proxy that cuts a link: ``tcp_proxy``), and hosts in network namespaces
(``netns``); the response manoeuvres and their figures (``manoeuvres``, pure) and the ground station
that flies them on ArduCopter or PX4 (``flight``).  Every process is started with
:mod:`etc_agent.fleet.child` and ended by its pid.
"""
