"""The compiled SVIS 1.0.5 MEX file of the original experiment (``svismex.mexa64``, Linux x86-64,
shipped in the original's repository under ``matlab/external_libs/svistoolbox-1.0.5/``) run
without MATLAB, to check :func:`dreyeve.foveation.foveate` against the very binary.

The file needs MATLAB's ``libmx``, ``libmex`` and ``libmat``: stand-ins answering its few ``mx*`` and
``mex*`` calls are compiled with the system C compiler and loaded first under those sonames. The
codec is then driven through its own (non-exported, but named in the file's symbol table)
functions, as the original's ``filter_given_resmap.m`` drives it: per colour channel
``sviscodec`` (``MatlabCODEC(rows, cols, 5)`` and ``SetSrcImage``), ``svissetresmap``
(``CODEC::SetResmap``), ``svisencode(c, rows / 2, cols / 2)`` (``CODEC::Encode``, ``Decode``,
``GetDestImage``), every buffer in MATLAB's column-major order. Not used by ``make test``:
``DREYEVE_SVIS_MEX=/path/to/svismex.mexa64`` turns on the test that uses it.
"""

from __future__ import annotations

import ctypes
import subprocess
import tempfile
from pathlib import Path

import numpy as np

#: The stand-ins: each call the MEX gateway could make, doing nothing (the codec itself is
#: called directly, so none of them is reached).
_STUBS = r"""
#include <stddef.h>
#include <stdlib.h>
void mexErrMsgTxt(const char *s) { abort(); }
int mexPrintf(const char *s, ...) { return 0; }
void *mxCreateNumericArray_700(int n, const int *d, int c, int r) { return 0; }
void *mxGetData(const void *a) { return 0; }
const int *mxGetDimensions_700(const void *a) { return 0; }
size_t mxGetM(const void *a) { return 0; }
size_t mxGetN(const void *a) { return 0; }
int mxGetNumberOfDimensions_700(const void *a) { return 0; }
double *mxGetPr(const void *a) { return 0; }
int mxIsComplex(const void *a) { return 0; }
int mxIsDouble(const void *a) { return 0; }
int mxIsUint8(const void *a) { return 0; }
"""

#: Demangled names of the functions used, as ``nm -C`` prints them.
_FUNCTIONS = {
    "ctor": "MatlabCODEC::MatlabCODEC(unsigned int, unsigned int, unsigned int)",
    "set_src": "MatlabCODEC::SetSrcImage(unsigned char*, unsigned long)",
    "codec": "MatlabCODEC::SVISCODEC()",
    "get_dest": "MatlabCODEC::GetDestImage(unsigned char*, unsigned long)",
    "set_resmap": "SVIS::CODEC::SetResmap(unsigned int, unsigned int, std::vector<unsigned "
                  "char, std::allocator<unsigned char> > const&) const",
    "encode": "SVIS::CODEC::Encode(int, int)",
    "decode": "SVIS::CODEC::Decode()",
    "expand_odd": "SVIS::ExpandOdd(SVIS::Image const*, SVIS::Image*)",
}
#: Bytes of a MatlabCODEC object (the gateway's ``operator new``), with room to spare.
_OBJECT_BYTES = 0x38 + 64
#: Pyramid levels the gateway builds.
LEVELS = 5


class _Vector(ctypes.Structure):
    """libstdc++'s std::vector<unsigned char>: begin, end, end of storage."""

    _fields_ = [("begin", ctypes.c_void_p), ("end", ctypes.c_void_p), ("cap", ctypes.c_void_p)]


class _Image(ctypes.Structure):
    """SVIS::Image: width, height, scale, pixels."""

    _fields_ = [("width", ctypes.c_uint), ("height", ctypes.c_uint), ("scale", ctypes.c_uint),
                ("pixels", ctypes.c_void_p)]


class SvisMex:
    """The MEX file's codec, callable from Python (one per process is enough)."""

    def __init__(self, path: str | Path):
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no such MEX file")
        self._dir = tempfile.TemporaryDirectory(prefix="svis-mex-")
        folder = Path(self._dir.name)
        (folder / "stubs.c").write_text(_STUBS)
        for name in ("libmx.so", "libmex.so", "libmat.so"):
            subprocess.run(["cc", "-shared", "-fPIC", f"-Wl,-soname,{name}", "-o",
                            str(folder / name), str(folder / "stubs.c")], check=True)
            ctypes.CDLL(str(folder / name), mode=ctypes.RTLD_GLOBAL)
        lib = ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)
        table = subprocess.run(["nm", "-C", "--defined-only", str(path)], check=True,
                               capture_output=True, text=True).stdout
        addresses = {}
        for line in table.splitlines():
            parts = line.split(" ", 2)
            if len(parts) == 3:
                addresses.setdefault(parts[2], int(parts[0], 16))
        base = ctypes.cast(lib.mexFunction, ctypes.c_void_p).value - addresses["mexFunction"]
        p, u, i, ul = ctypes.c_void_p, ctypes.c_uint, ctypes.c_int, ctypes.c_ulong
        types = {"ctor": (None, p, u, u, u), "set_src": (None, p, p, ul), "codec": (p, p),
                 "get_dest": (None, p, p, ul), "set_resmap": (None, p, u, u, p),
                 "encode": (None, p, i, i), "decode": (None, p),
                 "expand_odd": (None, ctypes.POINTER(_Image), ctypes.POINTER(_Image))}
        self._fn = {k: ctypes.CFUNCTYPE(*types[k])(base + addresses[name])
                    for k, name in _FUNCTIONS.items()}
        self._objects: list[ctypes.Array] = []  # the codecs are never freed, as in the gateway

    def foveate_map(self, image: np.ndarray, resolution_map: np.ndarray) -> np.ndarray:
        """(H, W, 3) uint8 frame, (H, W) uint8 resolution map -> the MEX file's foveated
        frame, each channel through its own codec."""
        rows, cols = resolution_map.shape
        resmap = np.ascontiguousarray(resolution_map.T)  # column-major, as MATLAB holds it
        vector = _Vector(resmap.ctypes.data, resmap.ctypes.data + resmap.size,
                         resmap.ctypes.data + resmap.size)
        out = np.empty_like(image)
        for ch in range(image.shape[2]):
            obj = ctypes.create_string_buffer(_OBJECT_BYTES)
            self._objects.append(obj)
            plane = np.ascontiguousarray(image[:, :, ch].T)
            self._fn["ctor"](ctypes.addressof(obj), rows, cols, LEVELS)
            self._fn["set_src"](ctypes.addressof(obj), plane.ctypes.data, rows * cols)
            codec = self._fn["codec"](ctypes.addressof(obj))
            self._fn["set_resmap"](codec, rows, cols, ctypes.addressof(vector))
            self._fn["encode"](codec, int(rows / 2), int(cols / 2))  # MATLAB's doubles, cast
            self._fn["decode"](codec)
            dest = np.empty(rows * cols, np.uint8)
            self._fn["get_dest"](ctypes.addressof(obj), dest.ctypes.data, rows * cols)
            out[:, :, ch] = dest.reshape(cols, rows).T
        return out

    def expand_odd(self, source: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
        """``SVIS::ExpandOdd`` of a (h, w) uint8 buffer (the C++'s own layout, x fast) into a
        (height, width) one, height in (2h, 2h + 1) and width in (2w, 2w + 1)."""
        height, width = shape
        src = np.ascontiguousarray(source, np.uint8)
        dest = np.zeros(shape, np.uint8)
        self._fn["expand_odd"](_Image(width, height, 1, src.ctypes.data),
                               _Image(width, height, 0, dest.ctypes.data))
        return dest
