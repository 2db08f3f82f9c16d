"""Kernel source and build options for one structural variant.

A variant is what changes the compiled code: the kernel (estimate or points), sampler
and randomization, integrand family or expression, dimension and lane width. Numbers
(N, seeds, parameters) are kernel arguments. The source is a short prelude of defines
followed by the kernel files with their ``#include "..."`` lines expanded in place, so the
program text is complete (PoCL's cache keys on it, and ``mcqcl source`` can print it).
"""
from __future__ import annotations

import dataclasses
import functools
import hashlib
import re
from dataclasses import dataclass
from pathlib import Path

from .catalog import tables
from .csource import CSource
from .catalog.registry import RANDOMIZATIONS, SAMPLERS, Integrand

LOG2_BLOCK = 12
"""log2 of the summation block: every block of 4096 consecutive indices is summed in one
lane, in order, whatever the launch geometry; that is what makes results bit-identical."""

BUILD_OPTIONS = ["-cl-std=CL1.2", "-cl-mad-enable"]


def kernel_dir() -> Path:
    """The kernels folder: entry points (``*.cl``) on top, headers in its rooms."""
    here = Path(__file__).resolve().parent
    for cand in (here / "kernels", here.parent / "kernels"):
        if cand.is_dir() and any(cand.rglob("mcq_common.h")):
            return cand
    raise FileNotFoundError("mcqcl kernels not found next to the package")


@functools.lru_cache(maxsize=1)
def kernel_files() -> dict[str, Path]:
    """Every kernel file by its name (names are unique across the rooms: an include
    names a file, not a path)."""
    out: dict[str, Path] = {}
    for p in sorted(kernel_dir().rglob("*")):
        if p.is_file() and p.suffix in (".h", ".cl"):
            if p.name in out:
                raise FileExistsError(f"two kernel files named {p.name}: {out[p.name]}, {p}")
            out[p.name] = p
    return out


def kernel_path(name: str) -> Path:
    """The path of kernel file ``name`` (``warps.h``, ``estimate.cl``)."""
    try:
        return kernel_files()[name]
    except KeyError:
        raise FileNotFoundError(f"no kernel file {name!r} in {kernel_dir()}") from None


_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"\s*$', re.M)


@functools.lru_cache(maxsize=None)
def _read(name: str) -> str:
    return kernel_path(name).read_text()


def expand(name: str, seen: set[str] | None = None) -> str:
    """The text of kernel file ``name`` with its quoted includes expanded once each."""
    seen = set() if seen is None else seen
    if name in seen:
        return ""
    seen.add(name)
    return CSource().comment(f"---- {name} ----").snippet(expand_text(_read(name), seen)).text()


def expand_text(text: str, seen: set[str] | None = None) -> str:
    """Generated kernel text with its quoted includes expanded (each file once)."""
    seen = set() if seen is None else seen
    return _INCLUDE.sub(lambda m: expand(m.group(1), seen), text)


@functools.lru_cache(maxsize=1)
def kernels_version() -> str:
    h = hashlib.sha256()
    # by file name, in name order: the same version whichever room a file sits in
    for name, p in sorted(kernel_files().items()):
        h.update(name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


def sampler_text(sampler: str, randomize: str, seen: set[str]) -> str:
    """mcq_common.h, the randomization's hooks (exactly one ``randomize_<name>.h``) and
    the sampler header, expanded: the start of every program that draws points."""
    return "\n".join([expand("mcq_common.h", seen), expand(RANDOMIZATIONS[randomize].header, seen),
                      expand(SAMPLERS[sampler].header, seen)])


@dataclass(frozen=True)
class Variant:
    kernel: str                      # "estimate", "metropolis" or "points"
    sampler: str
    randomize: str
    d: int | None = None             # compile-time dimension (estimate)
    lanes: int = 1
    integrand: tuple | None = None   # Integrand.structural_key (estimate)

    def defines(self) -> dict[str, str]:
        s = SAMPLERS[self.sampler]
        out = {"MCQ_W": str(self.lanes), "MCQ_LOG2_BLOCK": str(LOG2_BLOCK),
               RANDOMIZATIONS[self.randomize].define: "1"}
        if self.d is not None:
            out["MCQ_D"] = str(self.d)
            if s.halton_bases:
                out["MCQ_HALTON_BASES"] = ",".join(str(int(p)) for p in tables.first_primes(self.d))
        if self.integrand is not None and self.integrand[1]:
            out[self.integrand[1]] = "1"
        return out

    def prelude(self) -> CSource:
        """The variant's description and defines, before the kernel files."""
        src = CSource().comment(f"mcqcl variant: {self.describe()}")
        for k, v in self.defines().items():
            src.define(k, v)
        if self.integrand is not None and self.integrand[2] is not None:
            src.define("MCQ_USER_EXPR", f"({self.integrand[2]})")
            if self.integrand[4]:  # one generated line (mcqcl.catalog.expr): reductions
                src.define("MCQ_USER_HELPERS", self.integrand[4])
        return src

    def source(self) -> str:
        src = self.prelude()
        seen: set[str] = set()
        src.snippet(sampler_text(self.sampler, self.randomize, seen))
        if self.kernel in KERNEL_FILES:
            header, _, _, code, _ = self.integrand
            if code is not None:
                src.comment(f"---- generated: {header} ----").snippet(expand_text(code, seen))
            else:
                src.snippet(expand(header, seen))
            src.snippet(expand(KERNEL_FILES[self.kernel], seen))
        elif self.kernel == "points":
            src.snippet(expand("points.cl", seen))
        else:
            raise ValueError(self.kernel)
        return src.text()

    def describe(self) -> str:
        """The variant in one line (generated integrand code by its hash)."""
        integrand = self.integrand
        if integrand is not None and integrand[3] is not None:
            digest = hashlib.sha256(integrand[3].encode()).hexdigest()[:12]
            integrand = integrand[:3] + (f"<generated {digest}>",) + integrand[4:]
        text = repr(dataclasses.replace(self, integrand=integrand))
        return text.replace("*/", "* /")

    def key(self) -> tuple:
        return (kernels_version(), self)


KERNEL_FILES = {"estimate": "estimate.cl", "metropolis": "metropolis.cl"}
"""The kernel file of an estimation variant: the fused estimator, or Metropolis chains
(an integrand with a ``chain``, mcqcl/catalog/metropolis.py)."""


def estimate_variant(sampler: str, randomize: str, integrand: Integrand, d: int,
                     lanes: int = 8) -> Variant:
    kernel = "estimate" if integrand.chain is None else "metropolis"
    return Variant(kernel, sampler, randomize, d, lanes, integrand.structural_key)


def points_variant(sampler: str, randomize: str) -> Variant:
    return Variant("points", sampler, randomize)
