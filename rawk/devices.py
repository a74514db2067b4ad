"""EGL devices: what the driver reports of each, and the one that is a given CUDA device.

EGL and CUDA enumerate GPUs in different orders (and CUDA_VISIBLE_DEVICES renumbers CUDA's
only), so a CUDA index is not an EGL device index. The EGL extensions EGL_EXT_device_query
(device extensions, DRM device file), EGL_EXT_device_query_name (vendor, renderer) and
EGL_NV_device_cuda (the device's CUDA ordinal) are read here through ctypes on libEGL.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import os
from dataclasses import asdict, dataclass
from pathlib import Path

from .errors import ContextError

_EGL_EXTENSIONS = 0x3055
_EGL_VENDOR = 0x3053
_EGL_RENDERER_EXT = 0x335F
_EGL_DRM_DEVICE_FILE_EXT = 0x3233
_EGL_DRM_RENDER_NODE_FILE_EXT = 0x3377
_EGL_CUDA_DEVICE_NV = 0x323A
_MAX_DEVICES = 64


@dataclass(frozen=True)
class EglDevice:
    """One EGL device, by its index in eglQueryDevicesEXT's order (the index glcontext's
    ``device_index`` and ``rawk render --gpu`` without CUDA take)."""
    index: int
    extensions: tuple[str, ...]
    vendor: str | None = None          # EGL_EXT_device_query_name
    renderer: str | None = None
    cuda_device: int | None = None     # EGL_NV_device_cuda: the CUDA ordinal
    drm_device: str | None = None      # EGL_EXT_device_drm: /dev/dri/cardN
    render_node: str | None = None     # EGL_EXT_device_drm_render_node
    pci_bus_id: str | None = None      # the DRM device's PCI address, from sysfs

    def as_dict(self) -> dict:
        out = asdict(self)
        out["extensions"] = list(self.extensions)
        return out


def _egl():
    name = ctypes.util.find_library("EGL") or "libEGL.so.1"
    try:
        lib = ctypes.CDLL(name)
    except OSError:
        raise ContextError("EGL is missing: could not load libEGL.so.1") from None
    lib.eglGetProcAddress.restype = ctypes.c_void_p
    lib.eglGetProcAddress.argtypes = [ctypes.c_char_p]
    return lib


def _proc(lib, name: str, restype, *argtypes):
    addr = lib.eglGetProcAddress(name.encode())
    return ctypes.CFUNCTYPE(restype, *argtypes)(addr) if addr else None


def _pci_bus_id(drm_file: str | None) -> str | None:
    if not drm_file:
        return None
    link = Path("/sys/class/drm") / Path(drm_file).name / "device"
    try:
        return Path(os.path.realpath(link)).name if link.exists() else None
    except OSError:
        return None


def egl_devices() -> list[EglDevice]:
    """Every EGL device the driver lists (empty where EGL_EXT_device_enumeration is absent)."""
    lib = _egl()
    query = _proc(lib, "eglQueryDevicesEXT", ctypes.c_uint, ctypes.c_int,
                  ctypes.POINTER(ctypes.c_void_p), ctypes.POINTER(ctypes.c_int))
    string = _proc(lib, "eglQueryDeviceStringEXT", ctypes.c_char_p, ctypes.c_void_p, ctypes.c_int)
    attrib = _proc(lib, "eglQueryDeviceAttribEXT", ctypes.c_uint, ctypes.c_void_p, ctypes.c_int,
                   ctypes.POINTER(ctypes.c_ssize_t))
    if query is None:
        return []
    handles = (ctypes.c_void_p * _MAX_DEVICES)()
    count = ctypes.c_int(0)
    if not query(_MAX_DEVICES, handles, ctypes.byref(count)):
        return []

    def text(dev, name: int) -> str | None:
        if string is None:
            return None
        value = string(dev, name)
        return value.decode(errors="replace") if value else None

    devices = []
    for i in range(count.value):
        dev = handles[i]
        extensions = tuple((text(dev, _EGL_EXTENSIONS) or "").split())
        fields: dict = {}
        if "EGL_EXT_device_query_name" in extensions:
            fields.update(vendor=text(dev, _EGL_VENDOR), renderer=text(dev, _EGL_RENDERER_EXT))
        if "EGL_EXT_device_drm" in extensions:
            fields["drm_device"] = text(dev, _EGL_DRM_DEVICE_FILE_EXT)
            fields["pci_bus_id"] = _pci_bus_id(fields["drm_device"])
        if "EGL_EXT_device_drm_render_node" in extensions:
            fields["render_node"] = text(dev, _EGL_DRM_RENDER_NODE_FILE_EXT)
        if "EGL_NV_device_cuda" in extensions and attrib is not None:
            value = ctypes.c_ssize_t(-1)
            if attrib(dev, _EGL_CUDA_DEVICE_NV, ctypes.byref(value)) and value.value >= 0:
                fields["cuda_device"] = int(value.value)
        devices.append(EglDevice(i, extensions, **fields))
    return devices


def _visible_ordinal(cuda_index: int) -> int:
    """The CUDA ordinal the driver reports to EGL for this process's CUDA index: through
    CUDA_VISIBLE_DEVICES when it is a list of integers (CUDA renumbers the visible devices
    from 0; EGL does not see that variable)."""
    visible = os.environ.get("CUDA_VISIBLE_DEVICES")
    if not visible:
        return cuda_index
    entries = [e.strip() for e in visible.split(",") if e.strip()]
    if not all(e.lstrip("-").isdigit() for e in entries):
        return cuda_index     # UUIDs or MIG names: no integer mapping to apply
    if cuda_index >= len(entries):
        raise ContextError(f"gpu: CUDA device {cuda_index} is not visible "
                           f"(CUDA_VISIBLE_DEVICES={visible})")
    return int(entries[cuda_index])


@dataclass(frozen=True)
class Choice:
    """The EGL device a render uses and how it was chosen."""
    index: int | None                # EGL device index (None: EGL's default device)
    cuda_device: int | None          # the CUDA index asked for, when matched by CUDA
    matched_by: str                  # "default", "cuda" or "egl index"
    device: EglDevice | None

    def as_dict(self) -> dict:
        return {"egl_index": self.index, "cuda_device": self.cuda_device,
                "matched_by": self.matched_by,
                "egl_device": None if self.device is None else self.device.as_dict()}


def egl_device_for(cuda_index: int | None, devices: list[EglDevice] | None = None) -> Choice:
    """The EGL device of CUDA device ``cuda_index`` (this process's CUDA numbering). Where no
    EGL device reports a CUDA ordinal (Mesa, for one), the index is taken as an EGL device
    index, as glcontext's ``device_index``. None: EGL's default (the first device)."""
    if cuda_index is not None and (isinstance(cuda_index, bool) or not isinstance(cuda_index, int)
                                   or cuda_index < 0):
        raise ContextError(f"gpu: expected a device index >= 0, got {cuda_index!r}")
    devices = egl_devices() if devices is None else devices
    if cuda_index is None:
        return Choice(None, None, "default", devices[0] if devices else None)
    with_cuda = [d for d in devices if d.cuda_device is not None]
    if not with_cuda:
        if devices and cuda_index >= len(devices):
            raise ContextError(f"gpu: no EGL device {cuda_index}; this driver lists "
                               f"{len(devices)} (rawk info) and none reports a CUDA device")
        return Choice(cuda_index, None, "egl index",
                      devices[cuda_index] if cuda_index < len(devices) else None)
    ordinal = _visible_ordinal(cuda_index)
    for d in with_cuda:
        if d.cuda_device == ordinal:
            return Choice(d.index, cuda_index, "cuda", d)
    listed = ", ".join(f"EGL {d.index} = CUDA {d.cuda_device}" for d in with_cuda)
    raise ContextError(f"gpu: no EGL device is CUDA device {cuda_index} (driver ordinal "
                       f"{ordinal}); EGL reports {listed}")
