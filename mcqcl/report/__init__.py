"""What a person reads: report.md (markdown), report.html (html), the
convergence plots, point-set pictures and the lecture's gallery."""


def __getattr__(name):
    # mcqcl.report was the report.md module: its public names still answer here, lazily
    # (importing mcqcl.report.plots does not pull in the markdown writer).
    if name.startswith("_") or name in _SUBMODULES:
        raise AttributeError(f"module 'mcqcl.report' has no attribute {name!r}")
    import importlib

    markdown = importlib.import_module(f"{__name__}.markdown")
    try:
        return getattr(markdown, name)
    except AttributeError:
        raise AttributeError(f"module 'mcqcl.report' has no attribute {name!r}") from None


_SUBMODULES = {"markdown", "html", "plots", "qualityplots", "cli_plots", "gallery"}
