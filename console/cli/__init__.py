"""The `tugswarm` command.

    main.py    the parser and the subcommands (simulate, serve, report, replay, campaign, bench, ...)
    place.py   `tugswarm place`: design a layout (engine.placement) and write a scenario file
    capability.py  `tugswarm capability`: the limiting current per direction (engine.capability), table/JSON/PNG
"""

from .main import main

__all__ = ["main"]
