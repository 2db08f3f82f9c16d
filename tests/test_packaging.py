"""What `pip install .` ships: every package of the source tree and every kernel file.

An editable install (and the tests, run from the checkout) finds modules a wheel would
lack; this caught `mcqcl.analysis` missing from the wheel, which only subprocess tests
and a user's `mcqcl run` noticed."""
from pathlib import Path

import pytest

tomllib = pytest.importorskip("tomllib")  # Python >= 3.11

ROOT = Path(__file__).resolve().parents[1]


def test_every_source_package_is_listed_in_pyproject():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(cfg["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts)
             for p in (ROOT / "mcqcl").rglob("__init__.py")}
    assert found <= listed, f"not shipped by pip install: {sorted(found - listed)}"
    globs = cfg["package-data"]["mcqcl.kernels"]
    kernels = {p.relative_to(ROOT / "kernels").as_posix()
               for p in (ROOT / "kernels").rglob("*") if p.is_file()}
    shipped = {k for k in kernels if any(Path(k).match(g) and len(Path(k).parts) ==
                                         len(Path(g).parts) for g in globs)}
    assert shipped == kernels, f"kernel files not shipped: {sorted(kernels - shipped)}"
