"""Compare two pipeline run folders file by file (do two code versions train and evaluate alike).

Results (JSON, CSV, Markdown) and weights (``.safetensors``) must be equal byte for byte,
datasets (``.h5``) array by array; videos, logs, configs, TensorBoard files and
``timings.json`` are left out. Prints one JSON object: the files only one side has, how many
are identical, and for each differing file what differs (recorded absolute paths and speed
readings in checkpoint metadata differ between any two runs):

    git worktree add /tmp/before <rev>
    PYTHONPATH=/tmp/before/src compass --threads 1 pipeline --preset quick --workers 2 --root /tmp/a
    compass --threads 1 pipeline --preset quick --workers 2 --root /tmp/b
    python benchmarks/compare_runs.py /tmp/a/quick /tmp/b/quick
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import h5py
import numpy as np

SKIPPED_SUFFIXES = (".mp4", ".gif", ".png", ".log", ".yaml")


def _files(root: Path) -> dict[Path, Path]:
    return {
        p.relative_to(root): p
        for p in root.rglob("*")
        if p.is_file()
        and "tb" not in p.parts
        and p.suffix not in SKIPPED_SUFFIXES
        and p.name != "timings.json"
    }


def _h5_difference(a: Path, b: Path) -> str | None:
    with h5py.File(a) as x, h5py.File(b) as y:
        if sorted(x) != sorted(y) or not all(np.array_equal(x[n][()], y[n][()]) for n in x):
            return "arrays differ"
        attrs = sorted(n for n in x.attrs if str(x.attrs[n]) != str(y.attrs.get(n)))
    return f"attributes differ: {', '.join(attrs)}" if attrs else None


def _json_difference(a: Path, b: Path) -> str:
    x, y = json.loads(a.read_text()), json.loads(b.read_text())
    if isinstance(x, dict) and isinstance(y, dict):
        keys = sorted(k for k in x.keys() | y.keys() if x.get(k) != y.get(k))
        return f"keys differ: {', '.join(keys)}"
    return "bytes differ"


def compare(a: Path, b: Path) -> dict:
    """What differs between run folders ``a`` and ``b``."""
    fa, fb = _files(a), _files(b)
    different: dict[str, str] = {}
    identical = 0
    for rel in sorted(fa.keys() & fb.keys()):
        pa, pb = fa[rel], fb[rel]
        if pa.suffix == ".h5":
            why = _h5_difference(pa, pb)
        elif pa.read_bytes() == pb.read_bytes():
            why = None
        else:
            why = _json_difference(pa, pb) if pa.suffix == ".json" else "bytes differ"
        if why is None:
            identical += 1
        else:
            different[str(rel)] = why
    return {
        "only_in_a": sorted(str(k) for k in fa.keys() - fb.keys()),
        "only_in_b": sorted(str(k) for k in fb.keys() - fa.keys()),
        "identical": identical,
        "different": different,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("a", type=Path)
    parser.add_argument("b", type=Path)
    args = parser.parse_args()
    print(json.dumps(compare(args.a, args.b), indent=1))


if __name__ == "__main__":
    main()
