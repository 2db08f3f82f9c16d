"""Scores of 2-D projections (mcqcl.report.qualityplots.projection_scores / worst_projections),
the figure of the worst ones and `mcqcl plot-points --worst`; Sobol' at d = 21201 against
scipy."""
import numpy as np
import pytest
from scipy.stats import qmc

import mcqcl
from mcqcl import cli
from mcqcl.report import qualityplots as qp
from mcqcl.quality import QualityError, sobol_generator_matrices, t_value

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("metric", ["centered", "l2_star", "wrap_around", "mixture"])
def test_projection_scores_equal_device_discrepancy(dev, metric):
    x = mcqcl.points("halton", 80, 9, randomize="owen", seed=3, device=dev)
    every = qp.projection_scores(x, metric=metric)
    assert every.attrs["scan"] == "all 36 pairs"
    assert list(zip(every.i, every.j)) == [(i, j) for i in range(9) for j in range(i + 1, 9)]
    listed = qp.projection_scores(x, np.array([(4, 1), (0, 8), (2, 3)]), metric=metric)
    assert list(zip(listed.i, listed.j)) == [(1, 4), (0, 8), (2, 3)]
    i, j, band = qp._scores_band(np.ascontiguousarray(x.T), 3, metric)
    assert sorted(zip(i, j)) == [(a, a + k) for a in range(9) for k in (1, 2, 3) if a + k < 9]
    for frame in (every, listed):
        ref = [mcqcl.discrepancy(x[:, [a, b]], metric, device=dev)
               for a, b in zip(frame.i, frame.j)]
        np.testing.assert_allclose(frame.score, ref, rtol=0, atol=1e-13)
    ref = [mcqcl.discrepancy(x[:, [a, b]], metric, device=dev) for a, b in zip(i, j)]
    np.testing.assert_allclose(band, ref, rtol=0, atol=1e-13)


def test_projection_scores_tile_and_group_boundaries(dev, monkeypatch):
    # tiles of a few rows and groups of a few dimensions give the same numbers
    x = mcqcl.points("sobol", 50, 12, randomize="shift", device=dev)
    whole = qp.projection_scores(x)
    pairs = list(zip(whole.i, whole.j))
    monkeypatch.setattr(qp, "_TILE_BYTES", 8 * 7 * 50)
    monkeypatch.setattr(qp, "_GROUP_DIMS", 5)
    np.testing.assert_allclose(qp.projection_scores(x).score, whole.score, atol=1e-14)
    np.testing.assert_allclose(qp.projection_scores(x, pairs).score, whole.score, atol=1e-14)
    i, j, band = qp._scores_band(np.ascontiguousarray(x.T), 2, "centered")
    got = dict(zip(zip(i, j), band))
    assert len(got) == len(i) == 11 + 10
    i, j, _ = qp._scores_band(np.ascontiguousarray(x[:, :5].T), 2, "centered")  # one block
    assert sorted(zip(i, j)) == [(0, 1), (0, 2), (1, 2), (1, 3), (2, 3), (2, 4), (3, 4)]
    for (a, b), s in zip(pairs, whole.score):
        if b - a <= 2:
            assert got[(a, b)] == pytest.approx(s, abs=1e-14)


def test_projection_scores_subset_beyond_the_budget(dev, monkeypatch):
    monkeypatch.setattr(qp, "_ALL_PAIRS_WORK", 0)
    monkeypatch.setattr(qp, "_SAMPLE_DIMS", 10)
    x = mcqcl.points("halton", 32, 40, device=dev)
    sub = qp.projection_scores(x)
    pairs = set(zip(sub.i.tolist(), sub.j.tolist()))
    assert len(pairs) == len(sub)  # no pair twice
    band = {(a, a + k) for a in range(40) for k in range(1, qp._BAND + 1) if a + k < 40}
    assert band <= pairs
    sample = np.sort(np.random.default_rng(qp._SAMPLE_SEED).choice(40, 10, replace=False))
    assert pairs - band == {(a, b) for a in sample for b in sample if b - a > qp._BAND}
    assert sub.attrs["scan"].startswith(f"{len(band)} pairs (j, j + k), k = 1 .. 4, and ")
    full = qp.projection_scores(x, "all").set_index(["i", "j"]).score
    np.testing.assert_allclose(sub.score, full.loc[list(zip(sub.i, sub.j))], atol=1e-14)


def test_projection_scores_refuse_bad_arguments():
    x = np.random.default_rng(0).random((10, 4))
    with pytest.raises(QualityError, match=r"pairs: \(2, 4\) is not a pair of two dimensions "
                                           r"in 0 .. 3"):
        qp.projection_scores(x, [(0, 1), (2, 4)])
    with pytest.raises(QualityError, match=r"pairs: \(1, 1\)"):
        qp.projection_scores(x, [(1, 1)])
    with pytest.raises(QualityError, match="at least one pair"):
        qp.projection_scores(x, [])
    with pytest.raises(QualityError, match="expected None, 'all'"):
        qp.projection_scores(x, "some")
    with pytest.raises(QualityError, match="unknown discrepancy"):
        qp.projection_scores(x, metric="star")
    with pytest.raises(QualityError, match="d >= 2"):
        qp.projection_scores(x[:, :1])
    with pytest.raises(mcqcl.McqclError, match="top: expected"):
        qp.worst_projections("halton", 8, 3, top=0)


def test_worst_projections_find_halton_high_bases(dev):
    # Halton d = 30, N = 256: dimensions 29, 30 (bases 107, 109; 0-based 28, 29) lie on a
    # few lines; Owen scrambling breaks them up
    worst = qp.worst_projections("halton", 256, 30, top=10, device=dev)
    assert len(worst) == 10 and worst.attrs["scanned"] == 435
    assert (np.diff(worst.score) <= 0).all()
    assert set(worst.i) | set(worst.j) <= set(range(22, 30))  # the highest bases
    assert (28, 29) in set(zip(worst.i, worst.j))
    owen = qp.worst_projections("halton", 256, 30, randomize="owen", pairs=[(28, 29)],
                                top=None, device=dev)
    bad = worst.set_index(["i", "j"]).score[(28, 29)]
    assert bad > 50 * owen.score[0] and bad > 4 * worst.attrs["median"]
    assert bad == pytest.approx(mcqcl.discrepancy(
        mcqcl.points("halton", 256, 30, device=dev)[:, [28, 29]], device=dev), abs=1e-14)
    every = qp.worst_projections("halton", 256, 30, top=None, device=dev)
    assert len(every) == 435 and every.iloc[:10].equals(worst)


def test_sobol_21201_bad_pair_stays_bad_when_scrambled(dev):
    # The worst pair of the N = 256 scan: its 2-D net has t = 7 of m = 8, which nested
    # scrambling keeps; a typical pair has t = 2
    c = sobol_generator_matrices(21201, 8)
    assert t_value(c[[11418, 11422]], 8) == 7 and t_value(c[[8281, 8282]], 8) == 2
    pairs = [(11418, 11422), (8281, 8282)]
    none = qp.worst_projections("sobol", 256, 21201, pairs=pairs, top=None, device=dev)
    owen = qp.worst_projections("sobol", 256, 21201, randomize="owen", pairs=pairs,
                                top=None, device=dev)
    none, owen = (f.set_index(["i", "j"]).score for f in (none, owen))
    assert none[pairs[0]] > 300 * none[pairs[1]]
    assert owen[pairs[0]] > 100 * owen[pairs[1]]
    assert owen[pairs[0]] > 3 * (1.25 ** 2 - (13 / 12) ** 2) / 256  # iid points' E CD^2


def test_sobol_21201_equals_scipy_at_1024_points(dev):
    ours = mcqcl.points("sobol", 1024, 21201, device=dev)
    np.testing.assert_array_equal(ours, qmc.Sobol(21201, scramble=False).random(1024))


def test_worst_projections_plot_table(dev):
    fig, table = qp.worst_projections_plot([("halton", 30, ["none", "owen"]),
                                            ("sobol", 12, "none")], 64, top=2, device=dev)
    assert fig.axes[0].get_title().startswith("halton/none, d = 30: dims ")
    assert "x median" in fig.axes[0].get_title()
    assert " = none / " in fig.axes[2].get_title()
    assert len(fig.axes) == 3 * 2
    assert list(table.randomize) == ["none", "none", "owen", "owen", "none", "none"]
    h = table[table.sampler == "halton"]
    assert (h[h.randomize == "owen"][["i", "j"]].to_numpy()
            == h[h.randomize == "none"][["i", "j"]].to_numpy()).all()
    assert (h[h.randomize == "none"].ratio == 1).all()


def test_plot_points_worst_cli(dev, tmp_path, capsys):
    png = tmp_path / "worst.png"
    assert cli.main(["plot-points", "halton", "--n", "256", "--d", "30", "--worst", "3",
                     "--randomize", "none", "owen", "--out", str(png)]) == 0
    assert png.read_bytes()[:8] == PNG
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 3 and lines[0].startswith("dims 28,29: centered none: 0.01899, owen: ")
    assert cli.main(["plot-points", "halton", "--n", "16", "--d", "5", "--worst", "2",
                     "--pairs", "1,2", "--out", str(tmp_path / "x.png")]) == 2
    assert "give --pairs or --worst, not both" in capsys.readouterr().err
    assert cli.main(["plot-points", "halton", "--n", "16", "--d", "5", "--worst", "0",
                     "--out", str(tmp_path / "x.png")]) == 2
    assert "--worst: expected an integer >= 1" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()
