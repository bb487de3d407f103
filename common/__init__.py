"""islandgp engine: the robot world, programs, GP operators and the evaluator.

Everything here is pure and seeded: no network, no clocks in results, and disk only
where a room file is read or a picture is written on request.
"""
