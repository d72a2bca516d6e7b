"""tugsim: a simulated MAVLink fleet for a fleet file (`tugswarm tugsim`, `python -m console.tugsim`).

    sim.py   each tug's MAVLink endpoint, dead-man, arming, thrust curve; the barge they push; a tracker; a
             control endpoint for tests (kill, freeze, drop, unplug a radio)
"""
