"""``mcqcl gallery OUTDIR`` (mcqcl.report.gallery): every listed PNG is written and decodes at a
sensible size, a bad OUTDIR is refused with exit 2, and the numbers behind the pictures
against NumPy/SciPy oracles (strata, pixel counts, the radical inverse, the worst anchored
box against the exact star discrepancy, the exponential's mean and law, the disk and
hemisphere warps' densities)."""
import os

import numpy as np
import pytest
from PIL import Image
from scipy import stats
from scipy.stats import qmc

from mcqcl import cli, quality
from mcqcl.report import gallery
from mcqcl.errors import McqclError

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def written(tmp_path_factory, dev):
    out = tmp_path_factory.mktemp("gallery") / "sub"  # created by the command
    assert cli.main(["gallery", str(out)]) == 0
    return out


def test_every_file_is_a_png_of_sensible_size(written, capsys):
    assert sorted(p.name for p in written.iterdir()) == sorted(gallery.FIGURES)
    total = 0
    for name in gallery.FIGURES:
        path = written / name
        assert path.read_bytes()[:8] == PNG
        with Image.open(path) as im:
            im.load()
            w, h = im.size
        assert 300 <= w <= 2000 and 150 <= h <= 1600, (name, w, h)
        size = path.stat().st_size
        assert size < 400_000, (name, size)
        total += size
    assert total < 2_000_000


def test_only_writes_the_named_figures(tmp_path, dev, capsys):
    assert cli.main(["gallery", str(tmp_path), "--only", "radical_inverse.png"]) == 0
    assert [p.name for p in tmp_path.iterdir()] == ["radical_inverse.png"]
    assert capsys.readouterr().out.strip() == str(tmp_path / "radical_inverse.png")


def _refused(argv, capsys, *words):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert "OUTDIR" in err or "only" in err, err
    for w in words:
        assert w in err, err


def test_outdir_that_is_a_file_is_refused(tmp_path, capsys):
    f = tmp_path / "a.png"
    f.write_text("x")
    _refused(["gallery", str(f)], capsys, "is a file")
    _refused(["gallery", str(f / "sub")], capsys, "cannot create")
    assert f.read_text() == "x"


def test_unwritable_outdir_is_refused(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        if os.access(ro, os.W_OK):
            pytest.skip("running as a user who can write a mode 0500 directory (root)")
        _refused(["gallery", str(ro)], capsys, "not writable")
        _refused(["gallery", str(ro / "sub")], capsys, "cannot create")
    finally:
        ro.chmod(0o700)


def test_unknown_figure_is_refused(tmp_path, capsys):
    _refused(["gallery", str(tmp_path), "--only", "nope.png"], capsys, "nope.png",
             "disk.png")


# ---- the numbers behind the pictures --------------------------------------------------------
def _cells(x, k):
    return np.minimum(np.floor(x * k).astype(int), k - 1)


def test_strata_sets(tmp_path, dev):
    sets = gallery.strata_figure(tmp_path / "s.png", device=dev)
    for name, x in sets.items():
        assert x.shape == (16, 2) and np.all((x >= 0) & (x < 1)), name
    cells = _cells(sets["jittered"], 4)
    assert len({tuple(c) for c in cells}) == 16  # one point per stratum
    for name in ("latin_hypercube", "multi_jittered"):
        for j in range(2):  # one point per row (column) of 16
            assert sorted(_cells(sets[name][:, j], 16)) == list(range(16)), name
    assert len({tuple(c) for c in _cells(sets["multi_jittered"], 4)}) == 16
    with pytest.raises(McqclError, match="square number"):
        gallery.strata_figure(tmp_path / "t.png", n=15, device=dev)


def test_latin_hypercube_steps(tmp_path, dev):
    data = gallery.latin_hypercube_steps_figure(tmp_path / "l.png", device=dev)
    x = data["points"]
    n = len(x)
    diag, cols, last = (data[k] for k in ("1. jittered diagonal", "2. columns shuffled",
                                          "3. rows shuffled"))
    np.testing.assert_array_equal(last, x)
    np.testing.assert_array_equal(_cells(diag, n), np.column_stack([np.arange(n)] * 2))
    np.testing.assert_array_equal(_cells(cols[:, 1], n), np.arange(n))
    np.testing.assert_array_equal(cols[:, 0], x[:, 0])
    for p in (diag, cols, last):  # every step is a Latin hypercube with the same jitters
        for j in range(2):
            assert sorted(_cells(p[:, j], n)) == list(range(n))
        np.testing.assert_allclose(p * n - np.floor(p * n), x * n - np.floor(x * n),
                                   atol=1e-12)


def test_pixel_counts(tmp_path, dev):
    counts = gallery.pixel_figure(tmp_path / "p.png", device=dev)
    for (sampler, spp), count in counts.items():
        x = qmc.Sobol(2, scramble=False).random(spp * 16) if sampler == "sobol" else \
            qmc.Halton(d=2, scramble=False).random(spp * 16)
        oracle, _, _ = np.histogram2d(x[:, 1], x[:, 0], bins=4, range=[[0, 1], [0, 1]])
        np.testing.assert_array_equal(count, oracle)
        if sampler == "sobol":
            assert np.all(count == spp)  # a (0, m, 2)-net: spp in every pixel
    assert counts[("halton", 4)].max() > 4  # base 3 does not align with the pixels


def test_radical_inverse_table(tmp_path, dev):
    data = gallery.radical_inverse_figure(tmp_path / "r.png", device=dev)
    phi = [float(r["phi"]) for r in data["table"]]
    np.testing.assert_array_equal(phi, [0.5, 0.25, 0.75, 0.125, 0.625])
    np.testing.assert_array_equal(data["halton"], phi)
    assert [r["digits"] for r in data["table"]] == ["1", "10", "11", "100", "101"]
    x = qmc.Halton(d=1, scramble=False).random(64)[:, 0]
    np.testing.assert_array_equal([float(gallery.radical_inverse(i)) for i in range(64)], x)
    x3 = qmc.Halton(d=2, scramble=False).random(30)[:, 1]
    np.testing.assert_allclose([float(gallery.radical_inverse(i, 3)) for i in range(30)], x3,
                               rtol=0, atol=1e-15)


def test_worst_box_is_the_star_discrepancy(tmp_path, dev):
    data = gallery.discrepancy_box_figure(tmp_path / "b.png", device=dev)
    x = data["points"]
    fixed = data["fixed"]
    assert fixed["count"] == int(np.sum((x[:, 0] < 0.6) & (x[:, 1] < 0.5)))
    dstar, kind = data["star"]
    assert kind == "exact"
    assert data["worst"]["local"] == pytest.approx(dstar, abs=1e-12)
    rng = np.random.default_rng(3)
    for n in (5, 12, 30):
        y = rng.random((n, 2))
        assert gallery.anchored_box_discrepancy(y)["local"] == pytest.approx(
            quality.star_discrepancy(y)[0], abs=1e-12)


def test_exponential_free_flights(tmp_path, dev):
    data = gallery.exponential_figure(tmp_path / "e.png", device=dev)
    t, rate = data["t"], data["rate"]
    n = len(t)
    # mean 1/rate within 3 standard errors (sd of Exp(rate) is 1/rate)
    assert abs(t.mean() - 1 / rate) < 3 * (1 / rate) / np.sqrt(n)
    assert stats.kstest(t, stats.expon(scale=1 / rate).cdf).pvalue > 0.01
    np.testing.assert_allclose(t, -np.log1p(-data["u"]) / rate, rtol=1e-12)
    np.testing.assert_allclose(data["pdf"], rate * np.exp(-rate * t), rtol=1e-12)


def test_disk_wrong_and_right(tmp_path, dev):
    data = gallery.disk_figure(tmp_path / "d.png", device=dev)
    n = len(data["u"])
    r_wrong = np.hypot(*data["wrong"].T)
    r_right = np.hypot(*data["right"].T)
    assert np.all(r_right <= 1 + 1e-12) and np.all(r_wrong < 1)
    # uniform area density puts 1/4 of the points inside r = 1/2; r = u puts 1/2 there
    inner_wrong, inner_right = int(np.sum(r_wrong < 0.5)), int(np.sum(r_right < 0.5))
    assert stats.binomtest(inner_right, n, 0.25).pvalue > 0.01
    assert stats.binomtest(inner_wrong, n, 0.25).pvalue < 1e-10
    assert stats.binomtest(inner_wrong, n, 0.5).pvalue > 0.01
    np.testing.assert_allclose(r_right, np.sqrt(data["u"][:, 0]), rtol=1e-12)
    # the plotted ring densities: r = u falls from the centre outwards, sqrt(u) is flat
    dw, dr = data["density"]["r = u"], data["density"]["r = sqrt(u)"]
    assert dw[0] > 5 * dw[-1]
    assert np.all(np.abs(dr * np.pi - 1) < 0.35)


def test_hemisphere_densities(tmp_path, dev):
    data = gallery.hemisphere_figure(tmp_path / "h.png", device=dev)
    for w, mean_cos in (("uniform_hemisphere", 0.5), ("cosine_hemisphere", 2 / 3)):
        x = data[w][:, :3]
        np.testing.assert_allclose(np.sum(x * x, axis=1), 1, atol=1e-12)
        assert np.all(x[:, 2] >= 0)
        n = len(x)
        # E cos = 1/2 (pdf 1 in cos) and 2/3 (pdf 2 cos); Owen-scrambled Sobol' does far
        # better than the Monte Carlo standard error used here as the tolerance
        sd = np.sqrt(1 / 12) if w.startswith("uniform") else np.sqrt(1 / 2 - 4 / 9)
        assert abs(x[:, 2].mean() - mean_cos) < 3 * sd / np.sqrt(n)
    np.testing.assert_allclose(data["cosine_hemisphere"][:, 3],
                               data["cosine_hemisphere"][:, 2] / np.pi, rtol=1e-12)


def test_faure_breaks_the_lines(tmp_path, dev):
    sets = gallery.faure_figure(tmp_path / "f.png", device=dev)
    none, faure = sets["halton/none"], sets["halton/faure"]
    x = qmc.Halton(d=30, scramble=False).random(256)
    np.testing.assert_array_equal(none, x)
    r_none = np.corrcoef(none[:, 28], none[:, 29])[0, 1]   # dims 29, 30: bases 107, 109
    r_faure = np.corrcoef(faure[:, 28], faure[:, 29])[0, 1]
    assert r_none > 0.7 and abs(r_faure) < 0.15
    assert not np.array_equal(faure[:, 1:], none[:, 1:])


def test_warp_refuses_an_unknown_name(dev):
    with pytest.raises(McqclError, match="unknown warp 'polar'; choose one of exponential"):
        gallery.warp("polar", np.zeros((4, 2)), device=dev)
    x = gallery.warp("concentric_disk", np.array([[0.5, 0.5], [1.0, 0.5]]), device=dev)
    np.testing.assert_allclose(x[:, :2], [[0, 0], [1, 0]], atol=1e-15)


def test_koksma_hlawka_picture_numbers(tmp_path, dev):
    table = gallery.koksma_hlawka_figure(tmp_path / "k.png", ns=(16, 64, 256), device=dev)
    assert len(table) == len(gallery.KH_CASES) * len(gallery.KH_LINES) * 3
    assert (table["star_kind"] == "exact").all()
    assert table["holds"].astype(bool).all()
    assert (table["ratio"] > 1).all()
    owen = table[(table["randomize"] == "owen") & (table["integrand"] == "genz_gaussian")]
    assert owen["ratio"].iloc[-1] > 50  # the randomized error falls far below the bound


def test_the_mis_comparison_changes_no_global_matplotlib_state(tmp_path, dev):
    # comparison_figure once switched the process's backend (matplotlib.use("Agg")) and
    # drew through pyplot; a library must not change its caller's matplotlib.
    import subprocess
    import sys

    code = (
        "import sys, matplotlib\n"
        "matplotlib.use('svg')\n"
        "from mcqcl import gallery\n"
        f"res = gallery.mis_figure({str(tmp_path / 'mis.png')!r}, spp=1, ref_spp=4)\n"
        "assert matplotlib.get_backend() == 'svg', matplotlib.get_backend()\n"
        "assert 'matplotlib.pyplot' not in sys.modules\n"
        "assert set(res['rmse']) == {'bsdf', 'light', 'mis_balance', 'mis_power'}\n")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=600)
    with Image.open(tmp_path / "mis.png") as im:
        assert im.size[0] > 400 and im.size[1] > 100
