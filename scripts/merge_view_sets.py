"""Merge rendered view sets into one Washington-layout folder of symbolic links.

    python scripts/merge_view_sets.py OUT SET1 SET2 ...

Every ``category/category_instance/*.pcd`` of every set is linked as
``OUT/category/category_instance/<set>__<file>`` (the set's folder name keeps files of
several passes over one object apart), so sets rendered separately (another library,
another seed, more views of some categories) read as one dataset.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path


def merge(out: Path, sets: list[Path]) -> int:
    linked = 0
    for root in sets:
        for cloud in sorted(root.glob("*/*/*.pcd")):
            instance = cloud.parent
            target = out / instance.parent.name / instance.name / f"{instance.name}_{root.name}__{cloud.name[len(instance.name) + 1:]}"
            target.parent.mkdir(parents=True, exist_ok=True)
            if not target.exists():
                os.symlink(cloud.resolve(), target)
            linked += 1
    return linked


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("sets", type=Path, nargs="+")
    args = parser.parse_args()
    print(f"{merge(args.out, args.sets)} views linked under {args.out}")


if __name__ == "__main__":
    main()
