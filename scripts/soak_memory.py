"""Soak test of the memory store: SIGKILL a teaching process N times, verify after each.

Each kill lands at a random moment after the child acknowledged its first synced
teach event of that run; after each kill the store is reopened and checked (see
``memory._crashcheck``). Writes ``soak_memory.json`` to ``--out``.

Usage: ``.venv/bin/python scripts/soak_memory.py --kills 100 --out out/soak``
"""

from __future__ import annotations

import argparse
import logging
import shutil
import sys
import tempfile
from pathlib import Path

from graspling.evaluation.reporting import prepare_out, run_record, write_json
from graspling.memory import _crashcheck


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kills", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-delay", type=float, default=0.25,
                        help="longest wait (s) after the first acknowledgement before the kill")
    parser.add_argument("--out", default="out/soak")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(message)s")
    out = prepare_out(args.out)
    work = Path(tempfile.mkdtemp(prefix="graspling_soak_"))
    try:
        report = _crashcheck.run(work / "store", kills=args.kills, seed=args.seed,
                                 max_delay=args.max_delay)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    result = report.to_dict()
    delays = result.pop("kill_delays_ms")
    result["kill_delay_ms_min_median_max"] = [min(delays), sorted(delays)[len(delays) // 2],
                                             max(delays)] if delays else []
    write_json(out / "soak_memory.json",
               {**run_record("soak_memory", vars(args), seed=args.seed), "result": result,
                "kill_delays_ms": delays})
    print(f"kills {report.kills}  acknowledged {report.acknowledged}  persisted "
          f"{report.persisted}  in-flight persisted {report.in_flight_persisted}  "
          f"failures {len(report.failures)}  {report.seconds:.1f} s")
    for failure in report.failures[:20]:
        print("FAIL", failure)
    return 1 if report.failures else 0


if __name__ == "__main__":
    sys.exit(main())
