"""kind: koksma_hlawka studies: the grid upper bound on D* (never below the exact value,
converging to it), the study's table against scipy's Sobol' points and a Genz Gaussian
written out here, its own expectation conditions, and bad input."""
import json
import math

import numpy as np
import pandas as pd
import pytest
import yaml
from scipy import special
from scipy.stats import qmc

from mcqcl import cli, quality
from mcqcl.execute import lecture
from mcqcl import koksma_hlawka as kh
from mcqcl.errors import McqclError, StudyError


@pytest.mark.parametrize("n,d,seed", [(7, 2, 0), (40, 2, 1), (64, 3, 2), (25, 4, 3)])
def test_grid_upper_bound_is_above_the_exact_star_discrepancy(n, d, seed):
    rng = np.random.default_rng(seed)
    sets = [rng.random((n, d)), qmc.Sobol(d, scramble=False).random(n) if n & (n - 1) == 0
            else rng.random((n, d)), np.floor(rng.random((n, d)) * 8) / 8]
    for x in sets:
        exact = quality.star_discrepancy(x)[0]
        ks = (4, 16, 64) if d <= 3 else (4, 12)
        ups = [kh.star_discrepancy_upper(x, k) for k in ks]
        assert all(u >= exact - 1e-12 for u in ups)
        assert ups[-1] <= exact + 2 * d / ks[-1] + 1e-12 or ups[-1] <= ups[0]
    # and it converges: a fine grid in d = 2
    x = rng.random((30, 2))
    assert kh.star_discrepancy_upper(x, 2048) == pytest.approx(
        quality.star_discrepancy(x)[0], abs=2e-3)


def test_bound_kind_switches_to_upper_bound():
    x = np.random.default_rng(4).random((100, 2))
    v, kind = kh.star_discrepancy_bound(x, max_cells=1 << 20)
    assert kind == "exact" and v == quality.star_discrepancy(x)[0]
    v, kind = kh.star_discrepancy_bound(x, max_cells=1000, bound_cells=128 ** 2)
    assert kind == "upper_bound" and v == kh.star_discrepancy_upper(x, 127)
    with pytest.raises(McqclError, match="k: expected an integer >= 1"):
        kh.star_discrepancy_upper(x, 0)


STUDY = {"name": "kh_small", "kind": "koksma_hlawka", "seed": 1, "trials": 3,
         "n": [16, 64, 256], "dims": [2],
         "samplers": ["sobol", {"name": "sobol", "randomize": "owen"}],
         "integrands": [{"name": "genz_gaussian", "a": 2.0, "u": 0.3},
                        {"name": "genz_continuous", "a": 3.0, "u": 0.7, "dims": [3],
                         "n": [16, 64]}],
         "max_cells": 1 << 17, "bound_cells": 1 << 12,
         "expect": [{"bound_holds": True}, {"ratio_above": 2},
                    {"sampler": "sobol", "randomize": "none", "ratio_above": 1e9},
                    {"sampler": "sobol", "randomize": "none", "integrand": "genz_gaussian",
                     "quantity": "star", "slope": [-1.2, -0.5]}]}


def test_study_table_against_scipy(tmp_path, dev):
    path = tmp_path / "kh.yaml"
    path.write_text(yaml.safe_dump(STUDY))
    out = tmp_path / "out"
    assert cli.main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    tab = pd.read_csv(out / "koksma_hlawka.csv")
    a, u = 2.0, 0.3
    exact = (math.sqrt(math.pi) / (2 * a) * (special.erf(a * (1 - u)) + special.erf(a * u))) ** 2
    det = tab[(tab.sampler == "sobol") & (tab.randomize == "none")
              & (tab.integrand == "genz_gaussian")]
    assert det.n.tolist() == [16, 64, 256] and (det.trials == 1).all()
    for row in det.itertuples():
        x = qmc.Sobol(2, scramble=False).random(row.n)
        err = np.mean(np.exp(-a * a * np.sum((x - u) ** 2, axis=1))) - exact
        assert row.abs_error == pytest.approx(abs(err), rel=1e-9, abs=1e-15)
        assert row.star == quality.star_discrepancy(x)[0] and row.star_kind == "exact"
        assert row.bound == pytest.approx(row.variation * row.star)
        assert row.variation == pytest.approx(kh.hardy_krause_variation(
            "genz_gaussian", 2, a=a, u=u))
        assert row.holds
    d3 = tab[tab.d == 3]
    # 17^3 cells: exact; 65^3 > max_cells: the grid bound of 15^3 cells
    assert d3.n.tolist() == [16, 64] * 2
    assert d3.star_kind.tolist() == ["exact", "upper_bound"] * 2
    assert (tab[tab.randomize == "owen"].trials == 3).all()
    assert tab.holds.all()
    checks = pd.read_csv(out / "checks.csv")
    by = checks.groupby("expectation").passed.all()
    assert by.tolist() == [True, True, False, True]   # 1e9 cannot hold
    assert cli.main(["check", str(out)]) == 1
    assert json.loads((out / "run.json").read_text())["kind"] == "koksma_hlawka"
    # the run writes its reports; report.md counts cells, not the slopes' rows (a row
    # per cell and quantity)
    assert (out / "report.html").exists()
    report = (out / "report.md").read_text()
    cells = len(tab.drop_duplicates(["sampler", "randomize", "integrand", "d"]))
    assert f"- cells: {cells}\n" in report and cells < len(pd.read_csv(out / "slopes.csv"))
    # ... and names the quantity of each slopes row (else a cell's three rows look alike)
    for q in ("bound", "star", "error"):
        assert f"| sobol/owen · {q} |" in report
        assert f"sobol/owen · {q}</a>" in (out / "report.html").read_text()
    for name in ("koksma_hlawka_genz_gaussian_d2_sobol.png",
                 "koksma_hlawka_genz_gaussian_d2_sobol_owen.png",
                 "koksma_hlawka_genz_continuous_d3_sobol_owen.png"):
        assert (out / "plots" / name).exists()


@pytest.mark.parametrize("change,match", [
    ({"integrands": [{"name": "genz_oscillatory"}]},
     r"integrands\[0\]\.name: 'genz_oscillatory' has no closed-form Hardy–Krause variation "
     r"here; choose one of genz_gaussian"),
    ({"integrands": [{"name": "genz_gaussian", "u": 1.5}]}, r"integrands\[0\]: .*u"),
    ({"expect": [{"quantity": "star", "slope_below": -1}], "samplers": ["sobol"]}, None),
    ({"expect": [{"slope_below": -1}]},
     r"expect\[0\]\.quantity: a slope condition needs the quantity"),
    ({"expect": [{"ratio_above": -1}]}, r"expect\[0\]\.ratio_above: expected a number > 0"),
    ({"expect": [{"bound_holds": "yes"}]}, r"expect\[0\]\.bound_holds: expected true or false"),
    ({"expect": [{"bound_holds": True, "ratio_above": 2}]}, r"expect\[0\]: give exactly one"),
    ({"expect": [{"quantity": "errors", "slope_below": -1}]},
     r"expect\[0\]\.quantity: 'errors'; choose one of error, star, bound"),
    ({"samplers": ["gauss_legendre"]},
     r"samplers\[0\]\.name: 'gauss_legendre' is not a point-set sampler"),
    ({"max_cells": 10}, r"max_cells: expected an integer in 1024"),
    ({"colour": 1}, r"colour: unknown key"),
])
def test_bad_studies(tmp_path, change, match):
    from mcqcl.execute.koksma_hlawka_study import parse

    data = dict(STUDY, **change)
    if match is None:
        parse(data)
        return
    with pytest.raises(StudyError, match=match):
        lecture.run(data, tmp_path / "o")
    assert not (tmp_path / "o").exists()
