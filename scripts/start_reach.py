#!/usr/bin/env python3
"""How much arm a scene file's grasp starts ask for (docs/simulation.md, "Starts from the
paper's protocol").

For each grasp family and seed, `svm sim scene` gives the start (the base at the origin, heading
+x, the arm along -y) and the target. Two extensions are printed, each the one that brings the
grasp centre `DEPTH_M` past the target's front:

- along the arm, the gripper pointing where the arm points (wrist yaw 0, the base as it is);
- squared: the gripper along the surface's inward normal, the base turned as needed, so the
  wrist's yaw axis must lie `GRASP_CENTER_AHEAD_M` out along the normal from that point.

Both are set against the arm's 0.52 m. The geometry is the shipped URDF's, read off `svm sim fk`
(link_wrist_yaw and link_grasp_center, arm retracted, wrist level).

Usage: .venv/bin/python scripts/start_reach.py [--svm target/release/svm]
       [--scenes config/scenes/default.toml] [--seed 30000] [--episodes 100]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import subprocess
from typing import Any

ARM_MAX_M = 0.52
# The wrist's yaw axis 14.5 cm out along the arm and 2.1 cm behind the base's centre (x), the
# grasp centre 27 cm ahead of it (`svm sim fk --frame link_wrist_yaw`, `link_grasp_center`).
WRIST_OUT_M = 0.145
WRIST_BEHIND_M = 0.021
GRASP_CENTER_AHEAD_M = 0.27
DEPTH_M = 0.02
FAMILIES = ("knob-cabinet", "handle-cabinet", "knob-drawer")


def scene(svm: str, family: str, seed: int, scenes: str) -> dict[str, Any]:
    out = subprocess.run(
        [svm, "sim", "scene", "--task", family, "--seed", str(seed), "--scenes", scenes],
        capture_output=True, text=True, check=True,
    )
    description: dict[str, Any] = json.loads(out.stdout)
    return description


def needs(description: dict[str, Any]) -> tuple[float, float, str]:
    """(along the arm, squared, the door's hinge side or '') in metres of arm."""
    x, y, _ = description["target"]["point"]
    nx, ny, _ = description["target"]["normal"]
    flat = math.hypot(nx, ny)
    nx, ny = nx / flat, ny / flat
    along = -y - (WRIST_OUT_M + GRASP_CENTER_AHEAD_M) + DEPTH_M
    # The wrist's axis for the squared grasp; the base turns the arm's line onto it.
    wx = x + (GRASP_CENTER_AHEAD_M - DEPTH_M) * nx
    wy = y + (GRASP_CENTER_AHEAD_M - DEPTH_M) * ny
    squared = math.sqrt(max(wx * wx + wy * wy - WRIST_BEHIND_M**2, 0.0)) - WRIST_OUT_M
    side = ""
    articulation = description.get("articulation")
    if articulation and articulation["kind"] == "door":
        # The camera looks along -y, so its left is +x: a hinge there is a left-hinged door.
        side = "left-hinged" if articulation["anchor"][0] > x else "right-hinged"
    return along, squared, side


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--svm", default="target/release/svm")
    parser.add_argument("--scenes", default="config/scenes/default.toml")
    parser.add_argument("--seed", type=int, default=30000)
    parser.add_argument("--episodes", type=int, default=100)
    args = parser.parse_args()
    for family in FAMILIES:
        groups: dict[str, list[tuple[float, float]]] = {}
        for seed in range(args.seed, args.seed + args.episodes):
            arm_along, arm_squared, side = needs(scene(args.svm, family, seed, args.scenes))
            groups.setdefault(side, []).append((arm_along, arm_squared))
        for side, rows in sorted(groups.items()):
            along = [r[0] for r in rows]
            squared = [r[1] for r in rows]
            print(
                f"{family} {side or ''}".strip() + f": {len(rows)} starts; along the arm "
                f"median {statistics.median(along):.3f} m, max {max(along):.3f}, "
                f"{sum(a > ARM_MAX_M for a in along)} beyond {ARM_MAX_M}; squared median "
                f"{statistics.median(squared):.3f} m, max {max(squared):.3f}, "
                f"{sum(s > ARM_MAX_M for s in squared)} beyond"
            )


if __name__ == "__main__":
    main()
