"""Issue 25, item 6: each experiment's files, byte for byte, with 1 worker, with 2 workers, and
with 2 workers while 2 busy loops per core run; and the wall time of 1 worker against 2
(the fastest of --repeat alternating runs of each).

Every run is the real command (`python -m robota_gui experiment NAME`) in a child process,
with an empty sessions folder (so init and humans play their simulated volunteers on a
virtual clock into OUT/demo-sessions). The files compared are every NAME_* file the command
writes: the runs CSV, the summary CSV and Markdown and, unless --no-figures, the PNGs. The
commands run from a copy of the package made at the start, so other work in a shared checkout
cannot change the code between the runs compared.

    python benchmarks/bench_experiments_reproducible.py [--only init] [--no-figures]
"""

from __future__ import annotations

import argparse
import hashlib
import multiprocessing
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from busy_loops import BusyLoops, load_average, load_words

#: Sizes at which a cell is long enough for 2 processes to pay for their start.
SIZES = {
    "unreliability": ["--runs", "20"],
    "init": ["--runs", "20"],
    "humans": ["--runs", "20"],
    "adaptation": ["--runs", "12"],
}

#: CPU seconds of the latest command per (experiment, workers): the same work either way, so
#: when 2 workers are not faster the machine had no second core to give (other sessions' load;
#: with autogroup scheduling one session's processes share one session's part of the CPU).
CPU_S: dict[tuple[str, int], float] = {}


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def snapshot(root: Path) -> Path:
    """A copy of the package to run every command from: other work in a shared checkout
    must not change the code between the runs compared."""
    code = root / "code"
    package = Path(__file__).resolve().parents[1] / "robota_gui"
    shutil.copytree(package, code / "robota_gui", ignore=shutil.ignore_patterns("__pycache__"))
    return code


def run(name: str, workers: int, root: Path, tag: str, figures: bool) -> tuple[float, str, int]:
    """(wall s, hash of every NAME_* file, number of files) of one command; its CPU seconds
    (workers included) go to `CPU_S`."""
    out = root / f"{name}-{tag}"
    sessions = str(root / f"sessions-{tag}")
    cmd = [sys.executable, "-m", "robota_gui", "--sessions", sessions, "experiment", name,
           *SIZES[name], "--workers", str(workers), "--out", str(out)]  # fmt: skip
    if not figures:
        cmd.append("--no-figures")
    t0, cpu0 = time.perf_counter(), _children_cpu_s()
    code = root / "code"
    env = {**os.environ, "PYTHONPATH": str(code)}
    done = subprocess.run(cmd, capture_output=True, text=True, check=False, cwd=code, env=env)
    wall = time.perf_counter() - t0
    CPU_S[(name, workers)] = _children_cpu_s() - cpu0
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{done.stderr[-2000:]}")
    digest = hashlib.sha256()
    files = sorted(out.glob(f"{name}_*"))
    for path in files:
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    return wall, digest.hexdigest()[:16], len(files)


def _spin(n: int) -> int:
    total = 0
    for i in range(n):
        total += i
    return total


def parallel_control(n: int = 15_000_000) -> float:
    """How much faster 2 processes do 2 equal pieces of pure-Python work than 1 process does
    them one after the other, now: about 2 on an idle 2-core machine, about 1 when other
    sessions hold the cores (Linux's autogroup gives each session its part of the CPU, so more
    processes of one session do not get it more)."""
    t0 = time.perf_counter()
    _spin(n), _spin(n)
    one = time.perf_counter() - t0
    t0 = time.perf_counter()
    with multiprocessing.Pool(2) as pool:
        pool.map(_spin, [n, n])
    return one / (time.perf_counter() - t0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=tuple(SIZES), action="append")
    parser.add_argument("--no-figures", action="store_true", help="compare the data files only")
    parser.add_argument(
        "--repeat",
        type=int,
        default=2,
        help="runs of each worker count, alternating (2): "
        "the fastest counts, as other work on a shared machine only ever slows a run",
    )
    args = parser.parse_args(argv)
    names = args.only or list(SIZES)
    figures = not args.no_figures
    print(f"load before: {load_words(load_average())}")
    ok = True
    with tempfile.TemporaryDirectory(prefix="bench-repro-") as tmp:
        root = Path(tmp)
        snapshot(root)
        for name in names:
            walls: dict[int, list[float]] = {1: [], 2: []}
            hashes = set()
            for i in range(args.repeat):
                for workers in (1, 2):
                    wall, digest, n = run(name, workers, root, f"w{workers}-{i}", figures)
                    walls[workers].append(wall)
                    hashes.add(digest)
            h1 = h2 = hashes.pop() if len(hashes) == 1 else "DIFFERENT"
            w1, w2 = min(walls[1]), min(walls[2])
            c1, c2 = CPU_S[(name, 1)], CPU_S[(name, 2)]
            with BusyLoops(2) as busy:
                wb, hb, _ = run(name, 2, root, "busy", figures)
                load = load_average()
            control = parallel_control()
            same = h1 == h2 == hb
            ok = ok and same and w2 < w1
            print(
                f"{name:13s} {' '.join(SIZES[name])}: {n} files; "
                f"1 worker {w1:6.1f} s ({c1:.1f} CPU s), 2 workers {w2:6.1f} s "
                f"({c2:.1f} CPU s; {w1 / w2:.2f}x; pure-CPU control {control:.2f}x), "
                f"2 workers + {busy.n_loops} busy loops {wb:6.1f} s (load {load_words(load)}); "
                f"hashes {h1} {h2} {hb}: {'identical' if same else 'DIFFERENT'}"
            )
    print("all identical and 2 workers faster" if ok else "NOT all identical or not faster")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
