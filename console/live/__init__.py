"""Live mode: the console as a MAVLink ground station for real tugs (and for `tugswarm tugsim`).

    fleet.py    FLEET.toml: tugs (system id, endpoint, contact, u_max, thrust curve, profile, heartbeat rate,
                dead-man, ACK timeout), tracker, signing (key created on first use), margins and radio budget
                checked on load, unsigned links beyond loopback refused unless allow_unsigned
    signing.py  MAVLink 2 signing with the HMAC verified before the replay window is touched
    wire.py     endpoints, the one place that touches sockets and devices: make_endpoint by URL (urls.py),
                UDP (udp.py: udpin / udpout, bound and peer-filtered, the tracker's socket connected to its
                peer), serial radios and tugsim's pty radios (stream.py: pyserial, reopened after an unplug);
                frames and codecs (framing.py)
    link.py     the fleet link: heartbeats, link state OK / STALE / LOST, arming with COMMAND_ACK and retries
                (ACCEPTED marks armed at once), packets taken only from configured peers (drops counted),
                setpoint streaming (custom firmware or stock ArduPilot Rover), STATUSTEXT, the tracker
    acks.py     the link's acknowledged commands (arm, disarm, set mode): COMMAND_LONG, retries, COMMAND_ACK
    plant.py    MavlinkPlant: the loop's Plant over the fleet link (counters every tick, standing alarms)

pymavlink is used for its generated MAVLink 2 codec only (`pymavlink.dialects.v20.common`), never through
`mavutil`, so nothing here switches the process to MAVLink 1. MAVLINK20=1 is set for anyone who imports mavutil
later in the same process (MAVProxy runs as its own process).
"""

import os as _os
import sys as _sys

if "pymavlink.mavutil" not in _sys.modules:
    _os.environ.setdefault("MAVLINK20", "1")
    _os.environ.setdefault("MAVLINK_DIALECT", "common")
