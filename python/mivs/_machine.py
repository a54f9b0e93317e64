"""The CPU a number came from, as ``mivs info`` and the benchmarks name it."""

from __future__ import annotations

import platform
from pathlib import Path

__all__ = ["cpu_description"]


def cpu_description(cpuinfo: str | None = None) -> str:
    """The CPU's model name and, where /proc/cpuinfo gives them, its family and model numbers.

    One model name covers several generations ("AMD EPYC" is a Zen 3 without AVX-512 and a
    Zen 5 with it), so the numbers are part of the name. ``cpuinfo``: the text of
    /proc/cpuinfo (read when None); without it, what ``platform`` knows."""
    if cpuinfo is None:
        try:
            cpuinfo = Path("/proc/cpuinfo").read_text()
        except OSError:
            cpuinfo = ""
    fields = {}
    for line in cpuinfo.splitlines():
        if not line.strip():
            if fields:
                break  # the first processor's block is enough
            continue
        key, sep, value = line.partition(":")
        if sep:
            fields.setdefault(key.strip(), value.strip())
    name = fields.get("model name") or platform.processor() or platform.machine() or "unknown CPU"
    family, model = fields.get("cpu family"), fields.get("model")
    if family and model:
        return f"{name} (family {family}, model {model})"
    return name
