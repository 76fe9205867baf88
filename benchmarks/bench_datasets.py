"""Speed of the recordings: the synthetic recording and the log loader.

Prints, each beside its reference:

- ``make_recording()`` of the default 480 s at 25 Hz (12,000 frames): best of 3 after a warm-up
  (target: under 1 s, the bound the tests asserted before the speed moved here; about 0.1 s on
  the shared 2-core development machine);
- ``load_recording`` of each shared real log, as written and resampled (``fs=25``), when the logs
  are present in ``../shared/data`` (no target; the logs have 1,304 and 2,433 frames).

Run: ``python benchmarks/bench_datasets.py`` (a few seconds).
"""

import time
from pathlib import Path

from sklearn_gmoe.datasets import load_recording, make_recording

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def best_seconds(function, repeats=3):
    """Best wall-clock time of ``repeats`` calls, after one warm-up call."""
    function()
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        best = min(best, time.perf_counter() - start)
    return best


def main():
    seed = iter(range(100))
    default = best_seconds(lambda: make_recording(random_state=next(seed)))
    print(f"make_recording(), 480 s at 25 Hz (12,000 frames): {default:.3f} s   [target < 1 s]")
    logs = sorted(DATA.glob("*.txt")) if DATA.is_dir() else []
    if not logs:
        print(f"shared logs not found in {DATA}: load_recording not timed")
    for path in logs:
        plain = best_seconds(lambda: load_recording(path))
        resampled = best_seconds(lambda: load_recording(path, fs=25.0))
        print(f"load_recording({path.name}): {plain:.3f} s, with fs=25: {resampled:.3f} s   "
              f"[no target]")


if __name__ == "__main__":
    main()
