"""Load order of LLVM-carrying libraries around the first OpenGL context (a crash guard).

Without a GPU, MuJoCo renders through Mesa's llvmpipe. Mesa loads its driver
(``swrast_dri.so`` / ``libgallium``) with ``RTLD_GLOBAL``, which puts the system's
``libLLVM-NN.so`` into the process's global symbol scope. Triton's ``libtriton.so`` (torch's
compiler backend; ``torch.optim`` imports it through ``torch._dynamo`` when the first optimizer
is built, e.g. inside ``stable_baselines3.PPO(...)``) links its own, newer LLVM statically but
exports those symbols. Loaded after Mesa, the dynamic linker binds about 12,000 of them to the
system's libLLVM (global scope wins over the library's own definitions), and libtriton's static
initialisers crash with SIGSEGV (in ``llvm::DenseMap``, from ``PassBuilder.cpp``; seen with
triton 3.8.0 and Mesa's libLLVM-15). Loaded first, libtriton binds to itself, and since Python
loads it ``RTLD_LOCAL`` Mesa's later libLLVM never sees it: both then work.

:func:`prepare_gl` therefore loads ``libtriton.so`` before evgrasp creates its first GL context: a
plain ``dlopen`` of the 500 MB library (no Python import of triton), ~0.3 s and 17 MiB of private
memory, once. It does nothing when triton is not installed, when it is already loaded, or when a
libLLVM is already mapped (someone made a GL context before evgrasp: loading libtriton now is
the very crash, so it is left to whoever imports it). ``EVGRASP_PRELOAD_TRITON=0`` switches it
off.
"""

from __future__ import annotations

import ctypes
import importlib.util
import os
import sys
from pathlib import Path

ENV_SWITCH = "EVGRASP_PRELOAD_TRITON"
"""Environment variable; ``0`` disables :func:`prepare_gl`'s preload."""

_done = False


def triton_library() -> Path | None:
    """Path of the installed ``triton/_C/libtriton*.so``, or None. Imports nothing."""
    try:
        spec = importlib.util.find_spec("triton")
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.submodule_search_locations:
        return None
    for folder in spec.submodule_search_locations:
        found = sorted(Path(folder, "_C").glob("libtriton*.so"))
        if found:
            return found[0]
    return None


def llvm_mapped() -> bool:
    """Whether a shared libLLVM is already mapped into this process (Linux; else False)."""
    try:
        with open("/proc/self/maps", encoding="ascii", errors="replace") as f:
            return any("libLLVM" in line for line in f)
    except OSError:
        return False


def prepare_gl() -> bool:
    """Make the process safe for a later triton import; call before creating a GL context.

    Returns whether libtriton was loaded by this call. Cheap after the first call.
    """
    global _done
    if _done:
        return False
    _done = True
    if os.environ.get(ENV_SWITCH, "1") == "0" or "triton._C.libtriton" in sys.modules:
        return False
    lib = triton_library()
    if lib is None or llvm_mapped():
        return False
    try:
        ctypes.CDLL(str(lib), mode=os.RTLD_NOW | os.RTLD_LOCAL)
    except OSError:
        return False  # an unusable triton install fails later, where it is imported
    return True
