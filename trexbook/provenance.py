"""What every executed notebook records about where it ran: the machine and the versions of the packages."""

from __future__ import annotations

import os
import sys
from pathlib import Path


def machine() -> dict:
    """The CPU model and core count of this machine (recorded in every executed notebook)."""
    import platform

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "system": platform.system()}


#: the packages whose versions are recorded in every executed notebook
RECORDED_PACKAGES = ("trex-core", "torch", "numpy", "mujoco", "gymnasium", "mo-gymnasium", "scikit-learn", "pandas")


def versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": sys.version.split()[0]}
    for name in RECORDED_PACKAGES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "not installed"
    return out
