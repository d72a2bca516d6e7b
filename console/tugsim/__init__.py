"""tugsim: a simulated MAVLink fleet for a fleet file (`tugswarm tugsim`, `python -m console.tugsim`).

    sim.py      TugSim: the barge the tugs push (RK4), the sim thread (physics, heartbeats, setpoints, transits),
                the faults; its docstring is the whole behaviour and the control endpoint's routes
    tug.py      one simulated tug: endpoint, arming, mode, dead-man, thrust curve, counters
    tracker.py  the motion tracker: the pose through the scenario's camera model, ODOMETRY / ATT_POS_MOCAP
    control.py  the control endpoint for tests (HTTP on loopback: kill, freeze, drop, unplug a radio, state)
    cli.py      the command line; errors.py TugsimError
"""
