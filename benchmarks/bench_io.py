"""CPU cost of reading and writing one OpenSim model (issue 29: a batch
target's I/O).

    PYTHONPATH=. .venv/bin/python benchmarks/bench_io.py [MODEL.osim] [--repeat 5]

Times, as CPU seconds (time.process_time, best of ``--repeat``; the machine is
shared, so wall time means little): ``read_model`` of the file, and writing
every muscle's optimal_fiber_length, tendon_slack_length and
max_isometric_force (as a force-scaled batch target does) with
``write_osim_parameters``: alone, and right after reading the file (as a batch
target is written: the writer then uses the reader's parse, io/xml.py). Default model: the first batch cohort copy of
Rajagopal 2016 (/tmp/muscleopt-bench-batch/cohort/subject000.osim), else the
shared Rajagopal2016.osim.

Measured (subject000.osim, 898 KB, 80 muscles; shared 2-core machine at load 5-7,
CPU ms, best of 9; callgrind instructions in brackets):
    main (scan: a Python loop over every tag): read 53 (232 M), write 79-87 (522 M)
    issue 29 session 6: read 38-42 (178 M), write 14-20 (98 M), after the read 9-11 (51 M)
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

COHORT = Path("/tmp/muscleopt-bench-batch/cohort/subject000.osim")
SHARED = Path(__file__).resolve().parents[2] / "shared" / "models" / "opensim-models" / "Rajagopal2016.osim"


def best(function, repeat: int, before=None) -> float:
    """The least CPU time of ``repeat`` calls (``before`` runs untimed first)."""
    times = []
    for _ in range(repeat):
        if before is not None:
            before()
        start = time.process_time()
        function()
        times.append(time.process_time() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", nargs="?", default=str(COHORT if COHORT.exists() else SHARED))
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    from muscleopt.io import xml
    from muscleopt.io.formats.osim_write import write_osim_parameters
    from muscleopt.io.models import read_model

    def forget():  # the last parsed document, which a read and a write share (if any)
        if hasattr(xml, "_shared"):
            xml._shared = None

    model = read_model(args.model)
    values = {name: {"optimal_fiber_length": m.optimal_fiber_length * 1.01,
                     "tendon_slack_length": m.tendon_slack_length * 0.99,
                     "max_isometric_force": m.max_isometric_force * 1.1}
              for name, m in model.muscles.items()}
    read = best(lambda: read_model(args.model), args.repeat, forget)
    cold = best(lambda: write_osim_parameters(args.model, values), args.repeat, forget)
    after_read = best(lambda: write_osim_parameters(args.model, values), args.repeat,
                      lambda: (forget(), read_model(args.model)))
    print(f"{args.model}: {len(model.muscles)} muscles, {Path(args.model).stat().st_size:,} bytes")
    print(f"read                 {read * 1e3:7.1f} ms CPU (best of {args.repeat})")
    print(f"write                {cold * 1e3:7.1f} ms CPU")
    print(f"write after the read {after_read * 1e3:7.1f} ms CPU (a batch target's)")


if __name__ == "__main__":
    main()
