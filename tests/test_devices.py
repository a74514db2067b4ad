"""EGL devices: listed from the driver, and a CUDA index matched to its EGL device (the
orders differ, and CUDA_VISIBLE_DEVICES renumbers only CUDA's)."""
from __future__ import annotations

import pytest

import rawk
from rawk.cli import main
from rawk.devices import EglDevice, egl_device_for, egl_devices

# Two NVIDIA devices listed in the opposite order to CUDA's, then Mesa's software device.
NV = "EGL_NV_device_cuda EGL_EXT_device_drm"
DEVICES = [EglDevice(0, tuple(NV.split()), cuda_device=1, drm_device="/dev/dri/card1"),
           EglDevice(1, tuple(NV.split()), cuda_device=0, drm_device="/dev/dri/card0"),
           EglDevice(2, ("EGL_MESA_device_software",))]


def test_cuda_index_picks_the_egl_device_reporting_it(monkeypatch):
    monkeypatch.delenv("CUDA_VISIBLE_DEVICES", raising=False)
    assert egl_device_for(0, DEVICES).index == 1
    assert egl_device_for(1, DEVICES).index == 0
    choice = egl_device_for(1, DEVICES)
    assert choice.matched_by == "cuda" and choice.as_dict()["egl_device"]["cuda_device"] == 1
    with pytest.raises(rawk.ContextError, match="no EGL device is CUDA device 2.*EGL 0 = CUDA 1"):
        egl_device_for(2, DEVICES)


def test_cuda_visible_devices_renumbers_cuda_only(monkeypatch):
    # CUDA device 0 of this process is the driver's device 1: EGL device 0 here.
    monkeypatch.setenv("CUDA_VISIBLE_DEVICES", "1")
    assert egl_device_for(0, DEVICES).index == 0
    with pytest.raises(rawk.ContextError, match="CUDA device 1 is not visible"):
        egl_device_for(1, DEVICES)
    monkeypatch.setenv("CUDA_VISIBLE_DEVICES", "GPU-8f2a")    # UUIDs: no mapping to apply
    assert egl_device_for(0, DEVICES).index == 1


def test_without_cuda_ids_the_index_is_an_egl_index():
    mesa = [EglDevice(0, ("EGL_MESA_device_software",)), EglDevice(1, ())]
    assert egl_device_for(1, mesa).index == 1 and egl_device_for(1, mesa).matched_by == "egl index"
    assert egl_device_for(None, mesa).index is None
    with pytest.raises(rawk.ContextError, match="no EGL device 2"):
        egl_device_for(2, mesa)
    with pytest.raises(rawk.ContextError, match="expected a device index >= 0"):
        egl_device_for(-1, mesa)


def test_this_driver_lists_its_devices_and_info_prints_them(capsys):
    devices = egl_devices()
    assert devices and [d.index for d in devices] == list(range(len(devices)))
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    with rawk.Renderer(1, 1) as r:
        renderer = r.ctx.info["GL_RENDERER"]
    # EGL names the device as GL does, less the bus and CPU suffixes NVIDIA's GL_RENDERER adds
    # ("NVIDIA H100 80GB HBM3" of "NVIDIA H100 80GB HBM3/PCIe/SSE2").
    assert "0: " in out and renderer.split("/")[0] in out.split("GL_VENDOR")[0]
