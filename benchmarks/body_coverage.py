"""How close random bodies come to the shipped robots (``compass.sim.bodies``).

For N random bodies (kinds in turn, no exclusion), the distance from each shipped robot to
its nearest body in the physical embedding's normalised features, median over seeds; the
shipped robots' own pairwise distances beside it. It says how often a leave-one-out
``--min-distance`` would reject a body:

    python benchmarks/body_coverage.py [--counts 8,32,128] [--seeds 5]
"""

from __future__ import annotations

import argparse
import itertools
import json
import statistics

from compass.sim.bodies import body_distance, sample_bodies
from compass.sim.embodiments import builtin_embodiments, get_embodiment


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--counts", default="8,32,128")
    parser.add_argument("--seeds", type=int, default=5)
    args = parser.parse_args()
    robots = [get_embodiment(n) for n in builtin_embodiments()]
    pairs = {
        f"{a.name}-{b.name}": round(body_distance(a, b), 2) for a, b in itertools.combinations(robots, 2)
    }
    print(json.dumps({"shipped_pairwise": pairs}))
    for n in (int(c) for c in args.counts.split(",")):
        nearest = {
            r.name: round(
                statistics.median(
                    min(body_distance(b, r) for b in sample_bodies(n, seed=s)) for s in range(args.seeds)
                ),
                2,
            )
            for r in robots
        }
        print(json.dumps({"bodies": n, "seeds": args.seeds, "nearest_body_median": nearest}))


if __name__ == "__main__":
    main()
