#!/usr/bin/env python
"""Keep a random sample of a cosmic-ray session's mutants; mark the rest skipped.

A module like ``imptune.optim`` yields well over a thousand mutants; a fixed
random sample (same seed, same sample) gives a score with a known error bar
in minutes, and the same sample can be scored against two versions of the
tests (copy the session file after sampling)::

    cosmic-ray init tools/mutation/metrics.toml out/metrics.sqlite
    python tools/mutation_sample.py out/metrics.sqlite 40 --seed 13
    cosmic-ray exec tools/mutation/metrics.toml out/metrics.sqlite
    cr-report out/metrics.sqlite --show-pending; cr-rate out/metrics.sqlite

With ``n`` at least the number of mutants nothing is skipped.
"""

from __future__ import annotations

import argparse
import random
import sys

from cosmic_ray.work_db import WorkDB, use_db
from cosmic_ray.work_item import WorkerOutcome, WorkResult


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("session", help="cosmic-ray session file (after cosmic-ray init)")
    ap.add_argument("n", type=int, help="number of mutants to keep")
    ap.add_argument("--seed", type=int, default=13)
    args = ap.parse_args(argv)
    with use_db(args.session, WorkDB.Mode.open) as db:
        # ordered by the mutation, not by job id (random per init): the same seed
        # then picks the same mutants from every fresh session of the same code
        items = sorted(
            db.pending_work_items,
            key=lambda item: [
                (str(m.module_path), m.operator_name, m.occurrence) for m in item.mutations
            ],
        )
        pending = [item.job_id for item in items]
        keep = set(random.Random(args.seed).sample(pending, min(args.n, len(pending))))
        skipped = [job for job in pending if job not in keep]
        db.set_multiple_results(
            skipped,
            WorkResult(output="not in the sample", worker_outcome=WorkerOutcome.SKIPPED),
        )
    print(f"{args.session}: kept {len(keep)} of {len(pending)} mutants (seed {args.seed})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
