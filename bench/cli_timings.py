"""Benchmark: wall time of ``ptmc`` commands as a user runs them (a new process each time).

For each command: *cold*, with an empty cache folder (every run compiles the model, builds
the parser and, for ``simulate``, generates and compiles the code), and *warm*, on an
unchanged model whose cache entries exist (the second and later runs of a command). Each
figure is the best and the median of ``--repeat`` runs; the machine is named at the top.
Targets (warm): ``ptmc --help`` ≤ 0.15 s, ``check`` ≤ 0.4 s, ``simulate`` ≤ 0.5 s.

Run:  python bench/cli_timings.py [--repeat 7] [--ptmc PATH]

``--ptmc`` times another installation's ``ptmc`` (e.g. an older version, for a
before/after comparison); by default the one beside this Python.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

COMMANDS = {
    "--help": ["--help"],
    "check": ["check", "stdlib:seed001_ptu"],
    "modes": ["modes", "stdlib:seed001_ptu", "--state", "disconnected"],
    "matrices": ["matrices", "stdlib:seed001_ptu"],
    "simulate": ["simulate", "stdlib:modelica_first", "--t-end", "1", "-o", "{out}"],
    "simulate python": ["simulate", "stdlib:modelica_first", "--t-end", "1", "--backend",
                        "python", "-o", "{out}"],
}
TARGETS = {"--help": 0.15, "check": 0.4, "simulate": 0.5}


def run(command: list[str], env: dict[str, str]) -> float:
    start = time.perf_counter()
    result = subprocess.run(command, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    seconds = time.perf_counter() - start
    if result.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed:\n{result.stderr}")
    return seconds


def cpu_name() -> str:
    """The processor's model name (Linux), else what platform says."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=7, help="runs per figure (default 7)")
    parser.add_argument("--ptmc", default=str(Path(sys.executable).parent / "ptmc"),
                        help="the ptmc command to time (default: the one beside this Python)")
    args = parser.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, "
          f"{cpu_name()}, Python {platform.python_version()}, "
          f"load average {os.getloadavg()[0]:.2f}")
    print(f"ptmc: {args.ptmc}; best / median of {args.repeat} runs [s]")
    print(f"{'command':<16} {'cold best':>10} {'cold median':>12} {'warm best':>10} "
          f"{'warm median':>12}  target (warm)")
    with tempfile.TemporaryDirectory(prefix="ptmc-bench-") as scratch:
        out = str(Path(scratch) / "out.csv")
        for name, template in COMMANDS.items():
            command = [args.ptmc, *(a.replace("{out}", out) for a in template)]
            cold, warm = [], []
            for k in range(args.repeat):
                cache = Path(scratch) / f"cold-{name}-{k}"
                env = {**os.environ, "PTMC_CACHE_DIR": str(cache)}
                cold.append(run(command, env))
                shutil.rmtree(cache, ignore_errors=True)
            env = {**os.environ, "PTMC_CACHE_DIR": str(Path(scratch) / "warm")}
            run(command, env)  # fills the cache
            run(command, env)  # entries that a command adds on its second run (modes)
            warm = [run(command, env) for _ in range(args.repeat)]
            target = TARGETS.get(name)
            verdict = "" if target is None else (
                f"≤ {target:g} s: {'met' if min(warm) <= target else 'NOT met'}")
            print(f"{name:<16} {min(cold):10.3f} {statistics.median(cold):12.3f} "
                  f"{min(warm):10.3f} {statistics.median(warm):12.3f}  {verdict}")


if __name__ == "__main__":
    main()
