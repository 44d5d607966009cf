"""The full comparison sweep of issue 7: optimal vs analytic maneuver counts over solar profiles x dead-bands
x strategies, one closed-loop (or open-loop truth) run per Dask task on an embedded local cluster.

    PYTHONPATH=. python -m benchmarks.compare [--profiles moderate,critical,2001,2008,2016]
        [--deadbands-m 100,500,1000,3900] [--days 365] [--workers 2] [--out-dir benchmarks/results/compare]

Writes ``compare.csv``, ``compare.md`` (the table, the command, the wall time), ``counts.png``
(maneuvers vs dead-band per strategy and profile) and one D(t) overlay per cell (``drift_*.png``).
Profiles: the two synthetic presets of Galski & Orlando and three CelesTrak years — 2001 (maximum of
cycle 23), 2008 (the deep minimum), 2016 (declining phase of cycle 24).
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

from analytics import compare as compare_mod
from analytics.cli_support import dask_client


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profiles", default=",".join(compare_mod.DEFAULT_PROFILES))
    ap.add_argument("--deadbands-m", default=",".join(f"{d:g}" for d in compare_mod.DEFAULT_DEADBANDS_M))
    ap.add_argument("--strategies", default=",".join(compare_mod.STRATEGIES))
    ap.add_argument("--days", type=float, default=365.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out-dir", default=str(Path(__file__).resolve().parent / "results" / "compare"))
    args = ap.parse_args(argv)
    profiles = [p.strip() for p in args.profiles.split(",") if p.strip()]
    bands = [float(b) for b in args.deadbands_m.split(",") if b.strip()]
    strategies = [s.strip() for s in args.strategies.split(",") if s.strip()]
    cells = compare_mod.sweep_cells(profiles, bands, strategies, args.days, args.seed)
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()

    def progress(done: int, total: int) -> None:
        print(f"\r{done}/{total} cells, {time.perf_counter() - t0:.0f} s", end="", file=sys.stderr, flush=True)

    with dask_client(None, args.workers) as client:
        result = compare_mod.run_sweep(cells, client=client, progress=progress)
    print(file=sys.stderr)
    wall = time.perf_counter() - t0
    compare_mod.write_csv(result.rows, out / "compare.csv")
    cmd = " ".join(["PYTHONPATH=. python -m benchmarks.compare", *(argv if argv is not None else sys.argv[1:])])
    table = compare_mod.to_markdown(result.rows)
    text = "\n".join([
        "# Optimal vs analytic maneuver counts (issue 7)", "",
        f"Command: `{cmd}`", "",
        f"{len(cells)} cells ({len(profiles)} profiles x {len(bands)} dead-bands x {len(strategies)} strategies), "
        f"{args.days:g} days each, seed {args.seed}, {args.workers} Dask workers; wall {wall:.0f} s on a shared "
        f"2-core machine; run {datetime.now(UTC).strftime('%Y-%m-%d %H:%M UTC')}, Python "
        f"{platform.python_version()}.", "",
        "Closed-loop rows (constant-amplitude, kuga, galski, nlp-mpc) run on the truth with GPS noise and the "
        "on-board navigator, same seed for every strategy of a cell; nlp-open-loop is the optimal plan from "
        "perfect knowledge of the profile executed open loop in the truth (no feedback for the whole horizon, "
        "so its time outside shows the model error accumulating); count-lower-bound is the proven bound on the "
        "planner's model. Time outside is against the dead-band. Plots: counts.png, drift_*.png.", "",
        table, ""])
    (out / "compare.md").write_text(text)
    compare_mod.plot_counts(result.rows, out / "counts.png")
    compare_mod.plot_drift_overlays(result, out)
    print(text)


if __name__ == "__main__":
    main()
