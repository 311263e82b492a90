"""Batch forward kinematics throughput for 100 000 RM-101 poses, against a per-pose loop.

Target: at least 1 000 000 poses/s on a 2-core machine. Prints the figure and its ratio to
the per-pose loop measured in the same run (the baseline).
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from armcal.model.kinematics import forward, forward_batch
from armcal.model.robot import RobotModel

ROBOT = Path(__file__).resolve().parent.parent / "resources" / "robots" / "rm101.json"
POSES = 100_000
LOOP_POSES = 5_000
TARGET_POSES_PER_S = 1_000_000


def _best_of(repeats: int, work: Callable[[], object]) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        work()
        times.append(time.perf_counter() - start)
    return min(times) if repeats < 3 else statistics.median(times)


def main() -> None:
    model = RobotModel.load(ROBOT)
    rng = np.random.default_rng(0)
    limits = model.limits_rad
    joints = rng.uniform(limits[:, 0], limits[:, 1], size=(POSES, model.dof))

    batch_time = _best_of(7, lambda: forward_batch(model, joints))
    loop_time = _best_of(3, lambda: [forward(model, q) for q in joints[:LOOP_POSES]])
    batch_rate = POSES / batch_time
    loop_rate = LOOP_POSES / loop_time

    check = forward_batch(model, joints[:100])
    worst = max(np.abs(check[i] - forward(model, joints[i])).max() for i in range(100))
    print(f"batch FK, {POSES} RM-101 poses: {batch_time * 1e3:.1f} ms median, "
          f"{batch_rate:,.0f} poses/s (target {TARGET_POSES_PER_S:,})")
    print(f"baseline per-pose loop: {loop_rate:,.0f} poses/s")
    print(f"ratio batch/loop: {batch_rate / loop_rate:.0f}x; "
          f"target met: {'yes' if batch_rate >= TARGET_POSES_PER_S else 'NO'}; "
          f"max difference batch vs loop {worst:.1e} mm")


if __name__ == "__main__":
    main()
