"""OpenCL device selection and the program cache.

The default device is PoCL's CPU device (``pip install pocl-binary-distribution``). A
selector, from the ``device=`` argument or the ``MCQCL_DEVICE`` environment variable,
picks another in PyOpenCL's ``PYOPENCL_CTX`` style: ``"P"`` or ``"P:D"`` with platform
and device indices, or names (case-insensitive substrings), e.g. ``"pocl"``,
``"nvidia:0"``. Programs are built once per (context, structural variant) and memoized.
"""
from __future__ import annotations

import os
import threading
import warnings
from dataclasses import dataclass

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
                prg = _build(self.context, source() if callable(source) else source,
                             options)
                with self._lock:
                    self._programs[key] = prg
                    self._building.pop(key, None)
                    self.builds += 1
            return prg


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


def _pocl_hint() -> str:
    """Why PoCL may offer no device: POCL_CACHE_DIR set to the empty string (PoCL 3.0
    then lists its platform without devices)."""
    if os.environ.get("POCL_CACHE_DIR", None) == "":
        return ("; POCL_CACHE_DIR is set but empty, and PoCL then offers no device: unset "
                "it or name a directory")
    return ""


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
        raise McqclDeviceError(f"no OpenCL device found: {_INSTALL_HINT}{_pocl_hint()}")
    parts = selector.split(":", 1)
    platform = _pick(platforms, parts[0], "platform", lambda p: p.name)
    devices = platform.get_devices()
    if not devices:
        raise McqclDeviceError(f"device selector {selector!r}: platform {platform.name!r} "
                               f"has no devices{_pocl_hint()}")
    return _pick(devices, parts[1], "device", lambda d: d.name) if len(parts) > 1 else devices[0]


def selector_of(dev: "Device") -> str | None:
    """The "P:D" selector that names ``dev``'s OpenCL device (in any process on this
    host: the platforms' order is the ICD loader's), or None where it is not listed."""
    try:
        for p, platform in enumerate(cl.get_platforms()):
            for d, device in enumerate(platform.get_devices()):
                if device == dev.device:
                    return f"{p}:{d}"
    except cl.Error:
        return None
    return None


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
