"""Run every benchmark and write its figures into ``docs/PERFORMANCE.md`` (``make bench``).

    python benchmarks/report.py                  # all benchmarks, then docs/PERFORMANCE.md
    python benchmarks/report.py --only bench_link --out /tmp/PERFORMANCE.md

Each benchmark runs as its own process (``OPENBLAS_NUM_THREADS=1``, as ``train.py`` sets) and
prints its summary line last (``benchmarks/summary.py``). The section between the
``<!-- bench:begin -->`` / ``<!-- bench:end -->`` markers of the output file is replaced by a
dated table of those figures (with the machine, its load, and the git commit) and the
benchmarks' full printouts; the rest of the file (notes and history) is kept as written.
Timings depend on the machine and on what else runs on it: compare ratios measured in one run,
never absolute times across runs.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from summary import parse  # benchmarks/summary.py (the script's folder)

from sagin.atomic import write_text_atomic

ROOT = Path(__file__).resolve().parents[1]
BEGIN, END = "<!-- bench:begin -->", "<!-- bench:end -->"
BENCHMARKS: dict[str, list[str]] = {
    "bench_link": ["benchmarks/bench_link.py"],
    "bench_ckm": ["benchmarks/bench_ckm.py"],
    "bench_env": ["benchmarks/bench_env.py"],
    "bench_train": ["benchmarks/bench_train.py", "--updates", "11"],
    "bench_train_ckm": ["benchmarks/bench_train.py", "--algo", "mappo-rbhr-ckm", "--updates", "5"],
    "bench_scaling": ["benchmarks/bench_scaling.py"],
}
"""Name -> command line (relative to the repository root) of every benchmark in the report."""


def run_benchmark(argv: Sequence[str], timeout_s: float) -> tuple[str, int, float]:
    """(stdout + stderr, exit code, wall seconds) of one benchmark process."""
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, *argv], cwd=ROOT, env=env, capture_output=True, text=True,
        timeout=timeout_s, check=False,
    )  # fmt: skip
    return proc.stdout + proc.stderr, proc.returncode, time.perf_counter() - t0


def _commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
            check=True,
        ).stdout.strip()  # fmt: skip
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
            capture_output=True, text=True, check=True,
        ).stdout.strip()  # fmt: skip
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return out + (" (uncommitted changes)" if dirty else "")


def section(
    results: dict[str, tuple[list[str], str, int, float]], load: tuple[float, float]
) -> str:
    """The generated markdown between the markers."""
    lines = [
        BEGIN,
        f"## Latest run ({time.strftime('%Y-%m-%d %H:%M %Z')})",
        "",
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
        f"Python {platform.python_version()}; load average {load[0]:.1f} at the start and "
        f"{load[1]:.1f} at the end (other processes skew timings); commit {_commit()}. "
        "Written by `make bench` (`python benchmarks/report.py`).",
        "",
        "| benchmark | command | figures |",
        "|---|---|---|",
    ]
    for name, (argv, output, code, wall) in results.items():
        summary = parse(output)
        if code != 0 or summary is None:
            figures = f"**failed** (exit code {code}); see its output below"
        else:
            figures = ", ".join(f"{k} {v}" for k, v in summary.items() if k != "benchmark")
        lines.append(f"| {name} | `python {' '.join(argv)}` ({wall:.0f} s) | {figures} |")
    lines += ["", "<details><summary>Full output of each benchmark</summary>", ""]
    for name, (_, output, _, _) in results.items():
        lines += [f"### {name}", "", "```", output.rstrip(), "```", ""]
    lines += ["</details>", END]
    return "\n".join(lines)


def write_report(path: Path, generated: str) -> None:
    """Replace the generated section of ``path`` (or add it after the title), atomically."""
    text = path.read_text() if path.is_file() else "# Performance\n"
    if BEGIN in text and END in text:
        head, rest = text.split(BEGIN, 1)
        tail = rest.split(END, 1)[1]
        text = head + generated + tail
    else:
        title, _, body = text.partition("\n")
        text = f"{title}\n\n{generated}\n{body}"
    write_text_atomic(path, text)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "PERFORMANCE.md"))
    ap.add_argument(
        "--only", default=None, help=f"comma-separated names (default: all of {list(BENCHMARKS)})"
    )
    ap.add_argument("--timeout", type=float, default=1800.0, help="seconds per benchmark")
    args = ap.parse_args(argv)
    names = args.only.split(",") if args.only else list(BENCHMARKS)
    unknown = [n for n in names if n not in BENCHMARKS]
    if unknown:
        print(f"error: --only: unknown {unknown} (choose from {list(BENCHMARKS)})", file=sys.stderr)
        return 2
    load_start = os.getloadavg()[0]
    results = {}
    for name in names:
        print(f"{name}: python {' '.join(BENCHMARKS[name])} ...", flush=True)
        output, code, wall = run_benchmark(BENCHMARKS[name], args.timeout)
        results[name] = (BENCHMARKS[name], output, code, wall)
        print(f"  {'ok' if code == 0 else f'exit code {code}'} in {wall:.0f} s", flush=True)
    write_report(Path(args.out), section(results, (load_start, os.getloadavg()[0])))
    print(f"wrote {args.out}")
    return 0 if all(code == 0 for _, _, code, _ in results.values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
