"""Tugswarm application: the mission console around the pure numerics of `engine`.

    cli.py           the `tugswarm` command
    server.py        `serve`: wires loop, recorder, watchdog, API, viewer
    loop.py          the control loop: the only writer of mission state (commands in, snapshots out)
    commands.py      the commands other threads may submit
    plant.py         the Plant contract and the simulated plant
    watchdog.py      stall detection outside the loop; the live fail-safe
    auth.py          credentials, sessions, stations, Host/Origin checks
    guard.py         limits before work: body, rates, streams, connections, header deadline
    api.py           the REST API; recordings_api.py its recordings routes
    scene.py         the Viser operator scene (per client; replay); viewer_proxy.py its front door at /viewer/
    recording.py     MCAP writer and reader; store.py the recordings folder; report.py, reallocate.py tools
    replay.py        recorded states through the scene's drawing code
    campaign.py      batched campaigns (Dask); place.py `tugswarm place`
    live/            MAVLink ground station (fleet files, links, signing, plant)
    tugsim.py        a simulated MAVLink fleet
    web/, fleets/, campaigns/   the dashboard and the example fleets and campaigns (the repository's top-level
                     folders, installed here as package data: `data_dir`)
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

try:
    __version__ = version("tugswarm")  # the one place it is written: pyproject.toml
except PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0+unknown"


def data_dir(name: str) -> Path:
    """`web`, `fleets` or `campaigns`: inside the installed package (pip install .), else the repository's folder
    (a source checkout or an editable install)."""
    here = Path(__file__).resolve().parent
    for p in (here / name, here.parent / name):
        if p.is_dir():
            return p
    return here / name
