"""The one numba decorator every kernel uses: cached, strict IEEE arithmetic by default.

``FOURWS_FASTMATH=1`` turns on the fast-math flags ``nsz, arcp, contract, reassoc`` (never
``nnan``/``ninf``: NaN and inf must propagate so that the Python layers can raise on them).

numba's on-disk cache checks only the source file of each compiled function, not the files
of the kernels it calls: after an edit of ``physics/vehicle.py`` the cached task kernel would
still run the old plant. So the first import compares a fingerprint of every source file of
the package (names, sizes, modification times) and of the fast-math setting with the one
stored beside the caches and, when they differ, deletes the package's numba caches before
anything compiles.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from numba import njit

F = TypeVar("F", bound=Callable[..., Any])

# Strict IEEE by default. FOURWS_FASTMATH=1 compiles with the flags nsz, arcp, contract, reassoc
# (4-8 % faster on the vector env, but with them a kernel's last bits depend on numba's cache
# history: a process that loaded a kernel from the cache and one that compiled it disagreed in
# the last bit of the EKF's observations, while strict kernels agree; docs/performance.md)
FASTMATH: set[str] | bool = (
    {"nsz", "arcp", "contract", "reassoc"} if os.environ.get("FOURWS_FASTMATH", "0") == "1" else False
)
# FOURWS_NUMBA_CACHE=0 (read once, at the first import): this process compiles every kernel
# itself and loads none from numba's on-disk cache. With the fast-math flags a kernel's machine
# code depends on whether its callees were compiled in the same process (LLVM inlines them
# and may fuse or reorder arithmetic across the call) or loaded from the cache (a plain call),
# so two kernels that compute the same rows agree bit for bit only in a process that compiled
# both the same way; the test suite sets this when it runs with FOURWS_FASTMATH=1
# (tests/conftest.py). Strict kernels give the same bits either way.
CACHE: bool = os.environ.get("FOURWS_NUMBA_CACHE", "1") != "0"
_PKG = Path(__file__).resolve().parent.parent


def _fingerprint() -> str:
    h = hashlib.sha256()
    # numba's cache index does not tell the fast-math setting apart: toggling FOURWS_FASTMATH
    # must not load kernels compiled under the other setting
    h.update(f"fastmath={sorted(FASTMATH) if isinstance(FASTMATH, set) else FASTMATH};".encode())
    for path in sorted(_PKG.rglob("*.py")):
        st = path.stat()
        h.update(f"{path.relative_to(_PKG)}:{st.st_size}:{st.st_mtime_ns};".encode())
    return h.hexdigest()


def _drop_stale_caches() -> None:
    """Delete the package's numba caches when any of its sources changed since they were
    written (best effort: a read-only install keeps what it has)."""
    try:
        stamp = _PKG / "physics" / "__pycache__" / "fourws_sources.sha256"
        now = _fingerprint()
        if stamp.exists() and stamp.read_text() == now:
            return
        for pattern in ("*.nbi", "*.nbc"):
            for f in _PKG.rglob(pattern):
                f.unlink(missing_ok=True)
        stamp.parent.mkdir(exist_ok=True)
        stamp.write_text(now)
    except OSError:
        pass


_drop_stale_caches()


def jit(fn: F | None = None, *, inline: str = "never", parallel: bool = False, strict: bool = False) -> Any:
    """``numba.njit(cache=CACHE, fastmath=FASTMATH, inline=inline, parallel=parallel,
    error_model="numpy")``: a float division by zero gives inf or NaN as in numpy (which the
    envs refuse, naming the quantity) instead of a ZeroDivisionError, and the division checks
    no longer keep loops from vectorizing;
    ``strict=True``: no fast-math flags at all, for a kernel that must repeat numpy's arithmetic
    bit for bit (``contract`` fuses a x b + c into one rounding, ``reassoc`` reorders sums and
    products; helpers inlined into a strict kernel are compiled strict too)."""
    deco = njit(  # type: ignore[call-overload]
        cache=CACHE, fastmath=False if strict else FASTMATH, inline=inline, parallel=parallel, error_model="numpy"
    )
    return deco if fn is None else deco(fn)
