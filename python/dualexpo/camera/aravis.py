"""GenICam cameras through Aravis 0.8, called with ctypes on Debian's ``libaravis-0.8-0``.

Why ctypes: it needs only the runtime library (no PyGObject build, whose ABI must match the
interpreter, and no Rust -sys crate), works in any virtual environment, and the calls used are
ArvCamera's, which handle the feature namings of different makers (``ExposureTime`` or
``ExposureTimeAbs`` in us, ``Gain`` or ``GainRaw``), as the fake GigE camera needs.
"""

from __future__ import annotations

import ctypes as C
import ctypes.util
from typing import Tuple

import numpy as np

from .base import CameraError

__all__ = ["load", "AravisCamera", "device_ids"]

_P = C.c_void_p


class _GError(C.Structure):
    _fields_ = [("domain", C.c_uint32), ("code", C.c_int), ("message", C.c_char_p)]


_ERR = C.POINTER(_GError)
_lib = None
_gobj = None
_glib = None


def load():
    """The Aravis library (loaded once); CameraError where it is not installed."""
    global _lib, _gobj, _glib
    if _lib is not None:
        return _lib
    name = ctypes.util.find_library("aravis-0.8") or "libaravis-0.8.so.0"
    try:
        lib = C.CDLL(name)
        gobj = C.CDLL(ctypes.util.find_library("gobject-2.0") or "libgobject-2.0.so.0")
        glib = C.CDLL(ctypes.util.find_library("glib-2.0") or "libglib-2.0.so.0")
    except OSError as e:
        raise CameraError(f"Aravis 0.8 is not installed ({e}); on Debian: apt-get install libaravis-0.8-0") from None
    sig = {
        "arv_update_device_list": (None, []),
        "arv_get_n_devices": (C.c_uint, []),
        "arv_get_device_id": (C.c_char_p, [C.c_uint]),
        "arv_get_device_address": (C.c_char_p, [C.c_uint]),
        "arv_get_device_protocol": (C.c_char_p, [C.c_uint]),
        "arv_camera_new": (_P, [C.c_char_p, C.POINTER(_ERR)]),
        "arv_camera_get_exposure_time_bounds": (
            None,
            [_P, C.POINTER(C.c_double), C.POINTER(C.c_double), C.POINTER(_ERR)],
        ),
        "arv_camera_get_gain_bounds": (None, [_P, C.POINTER(C.c_double), C.POINTER(C.c_double), C.POINTER(_ERR)]),
        "arv_camera_set_exposure_time": (None, [_P, C.c_double, C.POINTER(_ERR)]),
        "arv_camera_get_exposure_time": (C.c_double, [_P, C.POINTER(_ERR)]),
        "arv_camera_set_gain": (None, [_P, C.c_double, C.POINTER(_ERR)]),
        "arv_camera_get_gain": (C.c_double, [_P, C.POINTER(_ERR)]),
        "arv_camera_is_exposure_auto_available": (C.c_bool, [_P, C.POINTER(_ERR)]),
        "arv_camera_is_gain_auto_available": (C.c_bool, [_P, C.POINTER(_ERR)]),
        "arv_camera_set_exposure_time_auto": (None, [_P, C.c_int, C.POINTER(_ERR)]),
        "arv_camera_set_gain_auto": (None, [_P, C.c_int, C.POINTER(_ERR)]),
        "arv_camera_set_acquisition_mode": (None, [_P, C.c_int, C.POINTER(_ERR)]),
        "arv_camera_set_trigger": (None, [_P, C.c_char_p, C.POINTER(_ERR)]),
        "arv_camera_software_trigger": (None, [_P, C.POINTER(_ERR)]),
        "arv_camera_get_payload": (C.c_uint, [_P, C.POINTER(_ERR)]),
        "arv_camera_create_stream": (_P, [_P, _P, _P, C.POINTER(_ERR)]),
        "arv_camera_start_acquisition": (None, [_P, C.POINTER(_ERR)]),
        "arv_camera_stop_acquisition": (None, [_P, C.POINTER(_ERR)]),
        "arv_buffer_new": (_P, [C.c_size_t, _P]),
        "arv_stream_push_buffer": (None, [_P, _P]),
        "arv_stream_timeout_pop_buffer": (_P, [_P, C.c_uint64]),
        "arv_stream_try_pop_buffer": (_P, [_P]),
        "arv_buffer_get_status": (C.c_int, [_P]),
        "arv_buffer_get_data": (_P, [_P, C.POINTER(C.c_size_t)]),
        "arv_buffer_get_image_width": (C.c_int, [_P]),
        "arv_buffer_get_image_height": (C.c_int, [_P]),
        "arv_buffer_get_image_pixel_format": (C.c_uint32, [_P]),
    }
    for fn, (res, args) in sig.items():
        f = getattr(lib, fn)
        f.restype, f.argtypes = res, args
    gobj.g_object_unref.argtypes = [_P]
    gobj.g_object_unref.restype = None
    glib.g_error_free.argtypes = [_ERR]
    glib.g_error_free.restype = None
    _lib, _gobj, _glib = lib, gobj, glib
    return lib


def devices() -> list:
    """(id, address, protocol) of every camera Aravis discovers."""
    lib = load()
    lib.arv_update_device_list()
    out = []
    for i in range(lib.arv_get_n_devices()):
        dec = lambda b: b.decode() if b else ""
        out.append(
            (dec(lib.arv_get_device_id(i)), dec(lib.arv_get_device_address(i)), dec(lib.arv_get_device_protocol(i)))
        )
    return out


def device_ids() -> list:
    return [d[0] for d in devices()]


def _resolve(device_id: str) -> str:
    """GigE Vision cameras are opened by their address: opened by name, Aravis may ask the camera to
    stream to the address of another interface than the one it answered on (a camera on loopback, or
    on one of several NICs), and no frame arrives."""
    for did, addr, proto in devices():
        if device_id in (did, addr) and proto == "GigEVision" and addr:
            return addr
    return device_id


_MONO8 = 0x01080001
_ACQUISITION_CONTINUOUS = 0  # ArvAcquisitionMode: CONTINUOUS = 0, SINGLE_FRAME = 1
_AUTO_OFF = 0


class AravisCamera:
    """One GenICam camera: auto exposure and gain off, software-triggered continuous acquisition."""

    def __init__(self, device_id: str, n_buffers: int = 4, timeout_s: float = 2.0) -> None:
        self.lib = load()
        self.id = device_id
        self.timeout_us = int(timeout_s * 1e6)
        self._cam = self._stream = None
        err = _ERR()
        cam = self.lib.arv_camera_new(_resolve(device_id).encode(), C.byref(err))
        self._check(err, f"open camera {device_id!r}")
        if not cam:
            raise CameraError(f"camera {device_id!r}: not found (available: {device_ids()})")
        self._cam = cam
        try:
            if self._call("arv_camera_is_exposure_auto_available"):
                self._call("arv_camera_set_exposure_time_auto", _AUTO_OFF)
            if self._call("arv_camera_is_gain_auto_available"):
                self._call("arv_camera_set_gain_auto", _AUTO_OFF)
            self._call("arv_camera_set_acquisition_mode", _ACQUISITION_CONTINUOUS)
            self._call("arv_camera_set_trigger", b"Software")
            payload = self._call("arv_camera_get_payload")
            err = _ERR()
            self._stream = self.lib.arv_camera_create_stream(cam, None, None, C.byref(err))
            self._check(err, "create stream")
            if not self._stream:
                raise CameraError(f"camera {device_id!r}: could not create a stream")
            for _ in range(n_buffers):
                self.lib.arv_stream_push_buffer(self._stream, self.lib.arv_buffer_new(payload, None))
            self._call("arv_camera_start_acquisition")
        except Exception:
            self.close()
            raise

    def _check(self, err, what: str) -> None:
        if err:
            msg = err.contents.message.decode(errors="replace") if err.contents.message else "unknown error"
            _glib.g_error_free(err)
            raise CameraError(f"camera {self.id!r}: {what}: {msg}")

    def _call(self, fn: str, *args):
        err = _ERR()
        out = getattr(self.lib, fn)(self._cam, *args, C.byref(err))
        self._check(err, fn.replace("arv_camera_", ""))
        return out

    def _bounds(self, fn: str) -> Tuple[float, float]:
        lo, hi = C.c_double(), C.c_double()
        self._call(fn, C.byref(lo), C.byref(hi))
        return lo.value, hi.value

    def exposure_bounds_us(self) -> Tuple[float, float]:
        return self._bounds("arv_camera_get_exposure_time_bounds")

    def gain_bounds(self) -> Tuple[float, float]:
        return self._bounds("arv_camera_get_gain_bounds")

    def set_exposure(self, exposure_us: float, gain: float) -> Tuple[float, float]:
        """Commands exposure (us) and gain (the camera's gain unit); returns what it reads back."""
        self._call("arv_camera_set_exposure_time", float(exposure_us))
        self._call("arv_camera_set_gain", float(gain))
        return self._call("arv_camera_get_exposure_time"), self._call("arv_camera_get_gain")

    def drain(self) -> int:
        """Returns frames already waiting (taken before the last command) to the stream; their count."""
        n = 0
        while True:
            buf = self.lib.arv_stream_try_pop_buffer(self._stream)
            if not buf:
                return n
            self.lib.arv_stream_push_buffer(self._stream, buf)
            n += 1

    def trigger(self) -> None:
        self._call("arv_camera_software_trigger")

    def pop(self) -> np.ndarray:
        """The next frame (Mono8 as (H, W) uint8), or CameraError if none comes in time."""
        buf = self.lib.arv_stream_timeout_pop_buffer(self._stream, self.timeout_us)
        if not buf:
            raise CameraError(f"camera {self.id!r}: no frame within {self.timeout_us / 1e6:.1f} s (disconnected?)")
        try:
            status = self.lib.arv_buffer_get_status(buf)
            if status != 0:
                raise CameraError(f"camera {self.id!r}: frame failed (ArvBufferStatus {status})")
            fmt = self.lib.arv_buffer_get_image_pixel_format(buf)
            if fmt != _MONO8:
                raise CameraError(f"camera {self.id!r}: pixel format 0x{fmt:08x} is not supported (Mono8 is)")
            size = C.c_size_t()
            data = self.lib.arv_buffer_get_data(buf, C.byref(size))
            w, h = self.lib.arv_buffer_get_image_width(buf), self.lib.arv_buffer_get_image_height(buf)
            if w * h > size.value:
                raise CameraError(f"camera {self.id!r}: short frame ({size.value} bytes for {w}x{h})")
            return np.ctypeslib.as_array(C.cast(data, C.POINTER(C.c_uint8)), (h, w)).copy()
        finally:
            self.lib.arv_stream_push_buffer(self._stream, buf)

    def close(self) -> None:
        """Stops acquisition and releases the stream, its buffers and the camera (idempotent)."""
        if self._cam:
            err = _ERR()
            self.lib.arv_camera_stop_acquisition(self._cam, C.byref(err))
            if err:
                _glib.g_error_free(err)  # a vanished camera cannot stop: release all the same
        if self._stream:
            while True:
                b = self.lib.arv_stream_try_pop_buffer(self._stream)
                if not b:
                    break
                _gobj.g_object_unref(b)
            _gobj.g_object_unref(self._stream)
            self._stream = None
        if self._cam:
            _gobj.g_object_unref(self._cam)
            self._cam = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass
