"""The modules' former flat paths (``mcqcl.scene``, ``mcqcl.config``, ``mcqcl.runner``,
...) keep working: importing one gives the module at its place in the packages
(``mcqcl.catalog.scene``: the same module object, so monkeypatching either is the same).
Installed by ``mcqcl/__init__.py``; lazy, so an old path costs nothing until used.
(``mcqcl.report`` is now the package; it answers the former module's names itself.)"""
from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys

FORMER = {
    "mcqcl.registry": "mcqcl.catalog.registry",
    "mcqcl.tables": "mcqcl.catalog.tables",
    "mcqcl.genz": "mcqcl.catalog.genz",
    "mcqcl.expr": "mcqcl.catalog.expr",
    "mcqcl.integrands": "mcqcl.catalog.integrands",
    "mcqcl.estimators": "mcqcl.catalog.estimators",
    "mcqcl.scene": "mcqcl.catalog.scene",
    "mcqcl.quadrature": "mcqcl.catalog.quadrature",
    "mcqcl.weights": "mcqcl.catalog.weights",
    "mcqcl.criteria": "mcqcl.catalog.criteria",
    "mcqcl.metropolis": "mcqcl.catalog.metropolis",
    "mcqcl.config": "mcqcl.study.config",
    "mcqcl.dryrun": "mcqcl.study.dryrun",
    "mcqcl.lecture_schema": "mcqcl.study.kinds",
    "mcqcl.executor": "mcqcl.execute.executor",
    "mcqcl.runner": "mcqcl.execute.runner",
    "mcqcl.progress": "mcqcl.execute.progress",
    "mcqcl.tolerance": "mcqcl.execute.tolerance",
    "mcqcl.metrics": "mcqcl.execute.metrics",
    "mcqcl.lecture": "mcqcl.execute.lecture",
    "mcqcl.consistency_study": "mcqcl.execute.consistency_study",
    "mcqcl.koksma_hlawka_study": "mcqcl.execute.koksma_hlawka_study",
    "mcqcl.store": "mcqcl.results.store",
    "mcqcl.results_schema": "mcqcl.results.schema",
    "mcqcl.check": "mcqcl.analysis.check",
    "mcqcl.htmlreport": "mcqcl.report.html",
    "mcqcl.plots": "mcqcl.report.plots",
    "mcqcl.qualityplots": "mcqcl.report.qualityplots",
    "mcqcl.cli_plots": "mcqcl.report.cli_plots",
    "mcqcl.gallery": "mcqcl.report.gallery",
}
"""Former path -> the module's place (see docs/ARCHITECTURE.md, module map)."""


class FormerPaths(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """A meta-path finder that answers a former path with the module at its new place."""

    def find_spec(self, name, path=None, target=None):
        if name in FORMER:
            return importlib.util.spec_from_loader(name, self)
        return None

    def create_module(self, spec):
        return importlib.import_module(FORMER[spec.name])

    def exec_module(self, module):
        pass


def install() -> None:
    if not any(isinstance(f, FormerPaths) for f in sys.meta_path):
        sys.meta_path.insert(0, FormerPaths())  # before any stale copy's finder


__all__ = ["FORMER", "FormerPaths", "install"]
