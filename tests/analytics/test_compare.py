"""The strategy sweep (analytics/compare.py) on a two-worker Dask LocalCluster: identical rows for a
seed whatever the worker count, explicit 'not available' rows for planners not in the build, the
proven count lower bound below every simulated count, writers and plots, and validation before work.

Short arcs: 3 days at +-100 m under the moderate profile (the first burn falls near day 1.8, Galski &
Orlando's +-100 m case), so every closed-loop strategy burns at least once.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest

from analytics import cli_support
from analytics import compare as C
from models.errors import InputError

DAYS = 3.0
STRATS = ["constant", "galski", "lower-bound", "nlp", "nlp-mpc"]


def _strip(rows: list[dict[str, object]]) -> list[dict[str, object]]:
    return [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]


def test_sweep_on_one_and_two_workers(tmp_path: Path) -> None:
    """One test (the sweep is the expensive part, so it runs once under pytest-xdist): identical rows for
    a seed with 1 and 2 workers, the row contents, the writers and the plots."""
    cells = C.sweep_cells(["moderate"], [100.0], STRATS, days=DAYS, seed=3)
    with cli_support.dask_client(n_workers=1) as one:
        r1 = C.run_sweep(cells, client=one)
    with cli_support.dask_client(n_workers=2) as two:
        r2 = C.run_sweep(cells, client=two)

    # identical whatever the worker count, in cell order
    assert _strip(r1.rows) == _strip(r2.rows)
    assert [(r["profile"], r["deadband_m"], r["strategy"]) for r in r1.rows] == \
        [(c.profile, c.deadband_m, c.strategy) for c in cells]
    assert set(r1.series) == set(r2.series)

    # rows
    rows = {r["strategy"]: r for r in r1.rows}
    for r in rows.values():
        assert set(C.ROW_FIELDS) <= set(r)
    for s in ("constant-amplitude", "galski"):
        r = rows[s]
        assert r["status"] == "ok", r["note"]
        assert r["maneuver_count"] >= 1
        assert r["total_delta_a_m"] > 0 and r["propellant_kg"] > 0 and r["time_outside_band_s"] >= 0
        # Galski Eq 14: dV = V Delta a / (2 a), V/(2a) ~ 0.522 mm/s per m (DESIGN.md)
        assert r["total_dv_mps"] / r["total_delta_a_m"] == pytest.approx(0.522e-3, rel=0.02)
    lb = rows["count-lower-bound"]
    if lb["status"] == "ok":
        assert lb["total_delta_a_m"] is None and lb["propellant_kg"] is None  # a bound, not a run
        assert lb["maneuver_count"] <= rows["galski"]["maneuver_count"]
    for s in ("nlp-open-loop", "nlp-mpc"):
        ok, _ = C.availability(s)
        r = rows[s]
        if not ok:
            assert r["status"] == "not available"
            assert all(r[k] is None for k in ("maneuver_count", "total_delta_a_m", "total_dv_mps", "propellant_kg",
                                              "time_outside_band_s"))
        else:
            assert r["status"] in ("ok", "not available", "error")
            if r["status"] != "ok":  # never a number without a run
                assert r["maneuver_count"] is None
    json.dumps(r1.rows)  # JSON-ready (the CLI prints them)

    # writers and plots
    p = C.write_csv(r1.rows, tmp_path / "cmp.csv")
    with p.open() as fh:
        table = list(csv.DictReader(fh))
    assert list(table[0]) == list(C.ROW_FIELDS)
    assert len(table) == len(r1.rows)
    md = C.write_markdown(r1.rows, tmp_path / "cmp.md", title="sweep").read_text()
    assert md.count("\n") == len(r1.rows) + 4 and "| profile |" in md
    png = C.plot_counts(r1.rows, tmp_path / "counts.png")
    assert png.read_bytes()[:4] == b"\x89PNG"
    overlays = C.plot_drift_overlays(r1, tmp_path / "ov")
    assert len(overlays) == 1 and overlays[0].read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize(("kwargs", "field"), [
    ({"strategies": ["bang-bang"]}, "strategies"),
    ({"deadbands_m": [0.0]}, "deadbands_m"),
    ({"deadbands_m": [math.inf]}, "deadbands_m"),
    ({"profiles": []}, "profiles"),
    ({"profiles": ["nonsense"]}, "a preset (moderate"),
    ({"profiles": ["1900"]}, "CelesTrak"),
    ({"days": 0.0}, "days"),
    ({"seed": -2}, "seed"),
    ({"scheduler": "tcp//nohost"}, "scheduler"),
])
def test_bad_inputs_fail_before_any_work(monkeypatch: pytest.MonkeyPatch, kwargs: dict[str, object],
                                         field: str) -> None:
    def no_cluster(*args: object, **kw: object) -> None:
        raise AssertionError("a cluster was started before the input was validated")

    monkeypatch.setattr(cli_support, "dask_client", no_cluster)
    args: dict[str, object] = {"profiles": ["moderate"], "deadbands_m": [100.0], "strategies": ["galski"],
                               "days": 2.0, "seed": 1, **kwargs}
    with pytest.raises(InputError) as exc:
        cli_support.run_compare(progress=False, **args)  # type: ignore[arg-type]
    assert field in str(exc.value)
