"""Start-up cost: ``workbench --help``, ``import dsr`` and ``import ga``, in fresh interpreters.

``python -m bench.startup [--runs N] [--against OTHER_TREE]`` prints the median CPU time (user +
sys of the child process) of each command; with ``--against`` it runs the same commands with
``PYTHONPATH`` at another checkout of the project, interleaved run by run with this one, and prints
the ratio.  CPU time, not wall time: on a loaded machine (other builds, other engineers) wall time
measures the queue for a core, CPU time what the start-up itself costs.  It also says whether
``import dsr`` loaded numba (it must not: the kernels load it on first use).
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _commands() -> dict[str, list[str]]:
    workbench = shutil.which("workbench") or str(Path(sys.executable).with_name("workbench"))
    return {
        "workbench --help": [workbench, "--help"],
        "import dsr": [sys.executable, "-c", "import dsr"],
        "import ga": [sys.executable, "-c", "import ga"],
    }


def _cpu_seconds(cmd: list[str], tree: Path) -> float:
    env = dict(os.environ, PYTHONPATH=str(tree))
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(cmd, env=env, cwd=tree, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def measure(runs: int = 15, against: Path | None = None) -> dict[tuple[str, str], float]:
    """Median CPU seconds per ``(tree label, command)``; trees alternate within every run."""
    trees = {"this": ROOT} if against is None else {"this": ROOT, "other": Path(against).resolve()}
    samples: dict[tuple[str, str], list[float]] = {}
    for _ in range(runs):
        for name, cmd in _commands().items():
            for label, tree in trees.items():
                samples.setdefault((label, name), []).append(_cpu_seconds(cmd, tree))
    return {key: statistics.median(values) for key, values in samples.items()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.startup", description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=15)
    parser.add_argument("--against", type=Path, default=None, help="another checkout to compare with")
    args = parser.parse_args(argv)
    medians = measure(args.runs, args.against)
    for name in _commands():
        line = f"{name:18s} {medians[('this', name)] * 1000:7.1f} ms"
        if args.against is not None:
            other = medians[("other", name)]
            line += f"   other {other * 1000:7.1f} ms   ratio {medians[('this', name)] / other:.3f}"
        print(line)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    probe = "import sys, dsr; print(any(m.split('.')[0] == 'numba' for m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True, check=True)
    print(f"numba loaded by import dsr: {out.stdout.strip()}")
    print(f"CPU user+sys medians of {args.runs} runs; load average {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
