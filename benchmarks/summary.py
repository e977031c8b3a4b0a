"""The one machine-readable line a benchmark prints last, which ``benchmarks/report.py`` reads
into ``docs/PERFORMANCE.md``: ``SUMMARY {"benchmark": ..., "<figure>": <number>, ...}``."""

from __future__ import annotations

import json

PREFIX = "SUMMARY "


def emit(benchmark: str, **figures: float | int | str | None) -> None:
    """Print the summary line of ``benchmark`` (floats rounded to 4 significant digits)."""
    rounded = {k: float(f"{v:.4g}") if isinstance(v, float) else v for k, v in figures.items()}
    print(PREFIX + json.dumps({"benchmark": benchmark, **rounded}), flush=True)


def parse(output: str) -> dict[str, float | int | str | None] | None:
    """The summary of a benchmark's printed ``output`` (its last summary line), or None."""
    lines = [line for line in output.splitlines() if line.startswith(PREFIX)]
    return json.loads(lines[-1][len(PREFIX) :]) if lines else None
