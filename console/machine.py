"""What a benchmark ran on: one line for every figure a benchmark or `campaign --bench` reports."""

from __future__ import annotations

import os
import platform

__all__ = ["machine"]


def machine() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), "")
    except OSError:
        cpu = platform.processor()
    try:
        load = f", load {os.getloadavg()[0]:.2f}"
    except OSError:
        load = ""
    return f"{cpu or platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}{load}"
