"""Tugswarm application: the mission console around the pure numerics of `engine`. One folder per part, each
with its own package map; who may import whom is written down in tests/test_imports.py and checked.

    state/       the snapshots the loop publishes (Snapshot, TugState, LoopStats)
    loop/        the control loop, the only writer (commands in, snapshots out); the Plant contract; the watchdog
    live/        MAVLink ground station (fleet files, links, signing, the live plant)
    door/        the front door of the API and the viewer: credentials, stations, limits before work, the
                 viewer's relay at /viewer/, the token serve keeps
    api/         the REST API: routes, request and response models
    viewer/      the Viser 3D operator scene (per client), replay
    recording/   MCAP recording contract, writer, reader, recovery, the recordings folder, reports, Foxglove live
    campaign/    batched campaigns (Dask)
    tugsim/      a simulated MAVLink fleet
    client/      the typed Python client and `tugswarm ctl`
    cli/         the `tugswarm` command and `tugswarm place`
    server.py    `serve`: wires loop, recorder, watchdog, API, viewer, Foxglove live
    machine.py   the machine line benchmarks and campaigns print
    web/, fleets/, campaigns/   the dashboard and the example fleets and campaigns (the repository's top-level
                 folders, installed here as package data: `data_dir`)
"""

from __future__ import annotations

from pathlib import Path

__version__: str   # set on first read (below)


def __getattr__(name: str) -> str:
    # `__version__` is read when asked for: importlib.metadata costs ~50 ms, a sixth of `tugswarm ctl`'s start-up.
    if name != "__version__":
        raise AttributeError(f"module 'console' has no attribute {name!r}")
    from importlib.metadata import PackageNotFoundError, version

    global __version__
    try:
        __version__ = version("tugswarm")  # the one place it is written: pyproject.toml
    except PackageNotFoundError:  # a source tree that was never installed
        __version__ = "0+unknown"
    return __version__


def data_dir(name: str) -> Path:
    """`web`, `fleets` or `campaigns`: inside the installed package (pip install .), else the repository's folder
    (a source checkout or an editable install)."""
    here = Path(__file__).resolve().parent
    for p in (here / name, here.parent / name):
        if p.is_dir():
            return p
    return here / name
