"""Where numba caches the compiled kernels: a folder named by a digest of every kernel
source, so a change to one kernel file recompiles the kernels of every file.

numba keys a file's cache by that file alone (its path, modification time and size): a
kernel calling a compiled function of *another* file kept the callee's old machine code
after the callee changed (seen with ``workers/chain_kernel.py`` calling
``shared/sphere_kernel.py``'s sphere test; touching the caller did not help). Pointing
``NUMBA_CACHE_DIR`` at ``<cache>/numba/<digest>`` makes a stale cross-file cache
impossible. :func:`configure` runs when :mod:`folifarm.shared` is imported, before numba
is; a ``NUMBA_CACHE_DIR`` set by the user wins. The cache root is ``FOLIFARM_CACHE_DIR``
(default ``~/.cache/folifarm``); spawned workers inherit the variable.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

_PACKAGES = ("shared", "workers", "coordinator")


def kernel_sources(root: Path) -> list[Path]:
    """The project's ``.py`` files that use numba, under ``root`` (the project's top)."""
    out = []
    for pkg in _PACKAGES:
        for f in sorted((root / pkg).rglob("*.py")):
            try:
                text = f.read_text(encoding="utf-8", errors="replace")
            except OSError:
                continue
            if "numba" in text and f.name != "numba_cache.py":
                out.append(f)
    return out


def kernels_digest(root: Path) -> str:
    """16 hex digits of SHA-256 over the kernel sources' relative paths and bytes."""
    h = hashlib.sha256()
    for f in kernel_sources(root):
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def configure() -> None:
    """Set ``NUMBA_CACHE_DIR`` (unless set) before numba is imported; never raises."""
    if "NUMBA_CACHE_DIR" in os.environ:
        return
    try:
        root = Path(__file__).resolve().parents[1]
        base = Path(os.environ.get("FOLIFARM_CACHE_DIR")
                    or Path.home() / ".cache" / "folifarm")
        os.environ["NUMBA_CACHE_DIR"] = str(base / "numba" / kernels_digest(root))
    except Exception:  # noqa: BLE001 - numba's default (__pycache__) then
        pass
