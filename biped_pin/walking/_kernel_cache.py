"""Keeps numba's on-disk cache of the compiled kernels consistent with their sources.

numba (``njit(cache=True)``) checks a cached function against the source file that defines
it, not against the files of the functions it calls: after an edit of ``kernel.py``, the
cached ``kernel_step.walk_step`` would still run the old right-hand side. :func:`ensure_fresh`
(called once when :mod:`biped_pin.walking.kernel` is imported, before anything is compiled or loaded)
hashes the kernel modules' sources together and, when the hash differs from the one stored
next to the cache, deletes the kernels' cache files so that numba recompiles them all.
Failures (a read-only installation) are ignored: numba then caches elsewhere and stays correct
for an unmodified install.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

#: Modules whose njit functions call each other (their caches live or die together).
KERNEL_MODULES: tuple[str, ...] = ("kernel", "kernel_step", "kernel_sensitivity", "kernel_rollout")


def ensure_fresh(package_dir: Path | None = None) -> bool:
    """Deletes stale kernel cache files; True when it did.

    Args:
        package_dir: The biped_pin package folder (default: this file's folder).
    """
    root = Path(__file__).resolve().parent if package_dir is None else Path(package_dir)
    digest = hashlib.sha256()
    for name in KERNEL_MODULES:
        digest.update((root / f"{name}.py").read_bytes())
    cache = root / "__pycache__"
    stamp = cache / "kernel_sources.sha256"
    try:
        if stamp.read_text(encoding="ascii").strip() == digest.hexdigest():
            return False
    except OSError:
        pass
    removed = False
    try:
        cache.mkdir(exist_ok=True)
        for name in KERNEL_MODULES:
            for path in list(cache.glob(f"{name}.*.nbi")) + list(cache.glob(f"{name}.*.nbc")):
                path.unlink()
                removed = True
        stamp.write_text(digest.hexdigest() + "\n", encoding="ascii")
    except OSError:
        return removed
    return removed
