"""OpenCL device selection and the program cache.

The default device is PoCL's CPU device (``pip install pocl-binary-distribution``). A
selector, from the ``device=`` argument or the ``MCQCL_DEVICE`` environment variable,
picks another in PyOpenCL's ``PYOPENCL_CTX`` style: ``"P"`` or ``"P:D"`` with platform
and device indices, or names (case-insensitive substrings), e.g. ``"pocl"``,
``"nvidia:0"``. Programs are built once per (context, structural variant) and memoized.

Built programs are also kept on disk, as the binaries the OpenCL runtime returns after
their first launch, under ``$MCQCL_CACHE_DIR/programs`` (default ``~/.cache/mcqcl``),
keyed by a digest of the source, the build options and the device (platform, device,
driver and, on a CPU, its instruction-set flags). A later process loads the binary
instead of building from source: on PoCL a cached source build still preprocesses
OpenCL's 1 MB of headers (~25 ms a program) and a binary taken after the first launch
carries the compiled work-group function too (~6 ms in all). A binary the runtime
refuses is deleted and the program built from source. ``MCQCL_PROGRAM_CACHE=0`` turns
the binaries off.
"""
from __future__ import annotations

import hashlib
import os
import tempfile
import threading
import warnings
from dataclasses import dataclass
from pathlib import Path

import pyopencl as cl

from .errors import McqclBuildError, McqclDeviceError, McqclTypeError

_INSTALL_HINT = ("install an OpenCL platform; the embedded CPU one is "
                 "'pip install pocl-binary-distribution'")


@dataclass
class Device:
    """A context and queue on one OpenCL device, with its program cache."""

    context: cl.Context
    queue: cl.CommandQueue

    def __post_init__(self) -> None:
        self._programs: dict = {}
        self._lock = threading.Lock()
        self._building: dict = {}   # key -> the lock of its build (one build per key)
        self.build_seconds: dict = {}
        """Seconds each prepared program took to build and first-launch, by
        :func:`mcqcl.engine.program_key` (filled by :func:`mcqcl.engine.prepare`)."""
        self.build_lanes: dict = {}
        """The lane count each prepared program was built with (1: a scalar fallback)."""
        self.builds = 0
        """Programs this device has built (misses of :meth:`program`'s cache): numbers
        that reach kernels as arguments share a program, so this counts structures."""
        self.binary_loads = 0
        """Of :attr:`builds`, those loaded from a binary on disk instead of compiled."""
        self._unsaved: dict = {}    # key -> where its binary goes, once first launched
        self._identity: str | None = None

    @property
    def device(self) -> cl.Device:
        return self.context.devices[0]

    @property
    def name(self) -> str:
        d = self.device
        return f"{d.platform.name} / {d.name}"

    def describe(self) -> dict:
        d = self.device
        return {"platform": d.platform.name, "platform_version": d.platform.version,
                "device": d.name, "device_version": d.version, "driver": d.driver_version,
                "compute_units": d.max_compute_units, "fp64": has_fp64(d)}

    def program(self, key, source, options: list[str]) -> cl.Program:
        """The built program for a variant ``key``, building it on first use. Threads
        may build different variants at once (the OpenCL compiler runs without the GIL);
        a variant is built once. ``source`` is the program's text, or a function that
        returns it, called only when the program is built (generating a text costs a few
        ms, and a study asks for its programs at every pass)."""
        with self._lock:
            prg = self._programs.get(key)
            if prg is not None:
                return prg
            building = self._building.setdefault(key, threading.Lock())
        with building:
            with self._lock:
                prg = self._programs.get(key)
            if prg is None:
                prg, path = self._load_or_build(source() if callable(source) else source,
                                                options)
                with self._lock:
                    self._programs[key] = prg
                    self._building.pop(key, None)
                    self.builds += 1
                    if path is None:
                        self.binary_loads += 1
                    elif path:
                        self._unsaved[key] = path
            return prg

    def keep(self, key) -> None:
        """Save the binary of the program built for ``key`` to the program cache, if it
        was compiled from source in this process. Call it after the program's first
        launch: the binary then holds the work-group function PoCL compiled for it, and
        a later process neither preprocesses, compiles nor generates code for it."""
        with self._lock:
            path = self._unsaved.pop(key, None)
            prg = self._programs.get(key) if path else None
        if prg is None:
            return
        try:
            blob = prg.get_info(cl.program_info.BINARIES)[0]
            if blob:
                path.parent.mkdir(parents=True, exist_ok=True)
                fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
                with os.fdopen(fd, "wb") as f:
                    f.write(blob)
                os.replace(tmp, path)
        except (OSError, cl.Error):
            pass    # a cache that cannot be written only costs the next run a build

    def _load_or_build(self, source: str, options: list[str]):
        """(program, where its binary should go): None where it came from a binary,
        "" where binaries are off."""
        root = program_cache_dir()
        if root is None:
            return _build(self.context, source, options), ""
        path = root / f"{self._digest(source, options)}.bin"
        try:
            blob = path.read_bytes()
        except OSError:
            blob = None
        if blob:
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", cl.CompilerWarning)
                    prg = cl.Program(self.context, [self.device], [blob]).build(
                        options=options)
                return prg, None
            except cl.Error:
                try:
                    path.unlink()
                except OSError:
                    pass
        return _build(self.context, source, options), path

    def _digest(self, source: str, options: list[str]) -> str:
        if self._identity is None:
            d = self.device
            parts = [d.platform.name, d.platform.version, d.name, d.version,
                     d.driver_version, str(d.address_bits)]
            if d.type & cl.device_type.CPU:
                parts.append(_cpu_flags())
            self._identity = "\n".join(parts)
        h = hashlib.sha256()
        for part in (self._identity, "\0".join(options), source):
            h.update(part.encode())
            h.update(b"\0\0")
        return h.hexdigest()[:40]


def cache_root() -> Path:
    """mcqcl's cache directory: ``$MCQCL_CACHE_DIR``, else ``$XDG_CACHE_HOME/mcqcl``,
    else ``~/.cache/mcqcl``."""
    root = os.environ.get("MCQCL_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "mcqcl")
    return Path(root)


def program_cache_dir() -> Path | None:
    """Where program binaries are kept, or None where ``MCQCL_PROGRAM_CACHE`` turns
    them off (0, false, no, off)."""
    if os.environ.get("MCQCL_PROGRAM_CACHE", "1").strip().lower() in ("0", "false", "no",
                                                                       "off"):
        return None
    return cache_root() / "programs"


_CPU_FLAGS: list = []


def _cpu_flags() -> str:
    """The first 'flags' line of /proc/cpuinfo (the instruction sets the compiled code may
    use), or "" where there is none."""
    if not _CPU_FLAGS:
        flags = ""
        try:
            with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
                for line in f:
                    if line.startswith(("flags", "Features")):
                        flags = line.split(":", 1)[-1].strip()
                        break
        except OSError:
            pass
        _CPU_FLAGS.append(flags)
    return _CPU_FLAGS[0]


def has_fp64(device: cl.Device) -> bool:
    return bool(device.double_fp_config) or "cl_khr_fp64" in device.extensions


def _platforms() -> list:
    try:
        platforms = cl.get_platforms()
    except cl.Error:
        platforms = []
    if not platforms:
        raise McqclDeviceError(f"no OpenCL platform found: {_INSTALL_HINT}")
    return platforms


def _pick(items, token: str, what: str, label):
    token = token.strip()
    if token.isdigit():
        idx = int(token)
        if idx >= len(items):
            raise McqclDeviceError(f"device selector: {what} index {idx} out of range; "
                             f"there are {len(items)}: " + "; ".join(
                                 f"{i}: {label(x)}" for i, x in enumerate(items)))
        return items[idx]
    matches = [x for x in items if token.lower() in label(x).lower()]
    if not matches:
        raise McqclDeviceError(f"device selector: no {what} matches {token!r}; available: "
                         + "; ".join(f"{i}: {label(x)}" for i, x in enumerate(items)))
    return matches[0]


def select_device(selector: str | None = None) -> cl.Device:
    """The cl.Device named by ``selector`` (or MCQCL_DEVICE, or PoCL's CPU device)."""
    platforms = _platforms()
    if selector is None:
        selector = os.environ.get("MCQCL_DEVICE") or None
    if selector is None:
        pocl = [p for p in platforms if "portable computing language" in p.name.lower()
                or "pocl" in p.name.lower()]
        for p in pocl + [p for p in platforms if p not in pocl]:
            devices = p.get_devices()
            if devices:
                return devices[0]
        raise McqclDeviceError(f"no OpenCL device found: {_INSTALL_HINT}")
    parts = selector.split(":", 1)
    platform = _pick(platforms, parts[0], "platform", lambda p: p.name)
    devices = platform.get_devices()
    if not devices:
        raise McqclDeviceError(f"device selector {selector!r}: platform {platform.name!r} has no devices")
    return _pick(devices, parts[1], "device", lambda d: d.name) if len(parts) > 1 else devices[0]


_DEVICES: dict = {}
_DEVICES_LOCK = threading.Lock()


def get_device(device=None) -> Device:
    """A :class:`Device` for a selector string, a cl.Device, a cl.Context, or a Device.

    Selectors resolve to one shared Device per OpenCL device in this process, so the
    program cache is shared too.
    """
    if isinstance(device, Device):
        return device
    if isinstance(device, cl.Context):
        return Device(device, cl.CommandQueue(device))
    if isinstance(device, cl.CommandQueue):
        return Device(device.context, device)
    if device is not None and not isinstance(device, (str, cl.Device)):
        raise McqclTypeError(f"device: expected a selector string such as '0:0' or 'pocl', "
                             f"a pyopencl Device, Context or CommandQueue, or an mcqcl "
                             f"Device; got {type(device).__name__}")
    dev = device if isinstance(device, cl.Device) else select_device(device)
    with _DEVICES_LOCK:
        found = _DEVICES.get(dev.int_ptr)
        if found is None:
            ctx = cl.Context([dev])
            found = Device(ctx, cl.CommandQueue(ctx))
            _DEVICES[dev.int_ptr] = found
        return found


def require_fp64(dev: Device) -> None:
    if not has_fp64(dev.device):
        raise McqclDeviceError(f"device {dev.name!r} has no double precision (cl_khr_fp64); "
                         "mcqcl estimates in float64: choose another device with "
                         "--device / MCQCL_DEVICE")


def _build(context: cl.Context, source: str, options: list[str]) -> cl.Program:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", cl.CompilerWarning)
            return cl.Program(context, source).build(options=options)
    except cl.RuntimeError as exc:
        raise McqclBuildError(f"OpenCL build failed:\n{exc}") from None
