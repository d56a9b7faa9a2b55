"""Where numba caches the compiled kernels, and keeping that cache consistent with their sources.

**Where** (:func:`configure`, called once when :mod:`biped_pin.walking.kernel` is imported, before
any kernel is decorated): the first writable folder of

1. the user's ``NUMBA_CACHE_DIR``;
2. the package's own ``__pycache__`` (numba's default; a development checkout or a user install);
3. a per-user cache folder, ``$XDG_CACHE_HOME/biped_pin/numba`` or ``~/.cache/biped_pin/numba``
   (a read-only system or container install);
4. none: the kernels are compiled in memory in every process, said once on stderr with its cost.

numba reads ``NUMBA_CACHE_DIR`` into ``numba.config.CACHE_DIR`` when it is imported, and looks
at ``config.CACHE_DIR`` again when each ``njit(cache=True)`` function is decorated, so the
choice sets both (worker processes inherit the variable). Without a writable folder
``njit(cache=True)`` raises at decoration time ("no locator available"), hence the kernels are
decorated with ``njit(cache=CACHE)``, ``CACHE`` being :func:`configure`'s answer.

**Fresh**: numba checks a cached function against the source file that defines it, not against
the files of the functions it calls: after an edit of ``kernel.py``, the cached
``kernel_step.walk_step`` would still run the old right-hand side. :func:`ensure_fresh` hashes
the kernel modules' sources together and, when the hash differs from the one stored next to the
cache, deletes the kernels' cache files so that numba recompiles them all.
"""

from __future__ import annotations

import hashlib
import os
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

#: Modules whose njit functions call each other (their caches live or die together).
KERNEL_MODULES: tuple[str, ...] = (
    "kernel",
    "kernel_impact",
    "kernel_dop853",
    "kernel_step",
    "kernel_sensitivity",
    "kernel_rollout",
    "kernel_surface",
)

#: Set in the environment once the in-memory fallback has been stated (worker processes stay quiet).
STATED_VARIABLE = "BIPED_PIN_KERNELS_IN_MEMORY"

_PACKAGE_DIR = Path(__file__).resolve().parent


@dataclass(frozen=True)
class CacheChoice:
    """Where the kernels are cached.

    Attributes:
        folder: The folder holding the kernels' cache files, None to compile in memory.
        numba_cache_dir: The value ``NUMBA_CACHE_DIR`` must have for numba to use ``folder``
            (None: numba's own default, the package's ``__pycache__``).
    """

    folder: Path | None
    numba_cache_dir: Path | None


def writable(folder: Path) -> bool:
    """True when ``folder`` exists or can be made and a file can be created in it (numba's own test)."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
    except OSError:
        return False
    return True


def user_cache_root(environ: dict[str, str] | os._Environ[str]) -> Path | None:
    """The per-user cache folder of biped_pin's kernels (XDG base directory rules), None without a home."""
    xdg = environ.get("XDG_CACHE_HOME", "")
    if os.path.isabs(xdg):
        return Path(xdg) / "biped_pin" / "numba"
    home = environ.get("HOME") or os.path.expanduser("~")
    return Path(home) / ".cache" / "biped_pin" / "numba" if os.path.isabs(home) else None


def numba_subfolder(package_dir: Path) -> str:
    """The folder numba uses under ``NUMBA_CACHE_DIR`` for the files of ``package_dir``."""
    from numba.core.caching import UserProvidedCacheLocator

    result: str = UserProvidedCacheLocator.get_suitable_cache_subpath(str(package_dir / "kernel.py"))
    return result


def choose(package_dir: Path, environ: dict[str, str] | os._Environ[str]) -> CacheChoice:
    """The first writable cache location, in the order of the module docstring."""
    roots: list[Path | None] = [Path(environ["NUMBA_CACHE_DIR"])] if environ.get("NUMBA_CACHE_DIR") else []
    roots += [None, user_cache_root(environ)]  # None: the package's own __pycache__
    for root in roots:
        if root is None and writable(package_dir / "__pycache__"):
            return CacheChoice(package_dir / "__pycache__", None)
        if root is not None and writable(folder := root / numba_subfolder(package_dir)):
            return CacheChoice(folder, root)
    return CacheChoice(None, None)


def configure(package_dir: Path | None = None) -> bool:
    """Points numba at a writable cache of the kernels and makes it fresh; False: compile in memory.

    Args:
        package_dir: The folder of the kernel modules (default: this file's folder).
    """
    import numba

    root = _PACKAGE_DIR if package_dir is None else Path(package_dir)
    choice = choose(root, os.environ)
    if choice.numba_cache_dir is not None:
        os.environ["NUMBA_CACHE_DIR"] = str(choice.numba_cache_dir)
        numba.config.CACHE_DIR = str(choice.numba_cache_dir)  # type: ignore[attr-defined]  # set at import from the environment
    if choice.folder is None:
        if not os.environ.get(STATED_VARIABLE) and sys.stderr is not None:
            print(
                f"biped_pin: no writable cache folder for the compiled kernels ({root / '__pycache__'}, "
                f"{user_cache_root(os.environ) or '~/.cache'}); compiling them in memory costs 30-60 s "
                "of compile time in every process; set NUMBA_CACHE_DIR to a writable folder to keep them",
                file=sys.stderr,
            )
            os.environ[STATED_VARIABLE] = "1"
        return False
    ensure_fresh(root, choice.folder)
    return True


def ensure_fresh(package_dir: Path | None = None, cache: Path | None = None) -> bool:
    """Deletes stale kernel cache files; True when it did.

    Args:
        package_dir: The biped_pin package folder (default: this file's folder).
        cache: The folder of the kernels' cache files (default: the package's ``__pycache__``).
    """
    root = _PACKAGE_DIR if package_dir is None else Path(package_dir)
    digest = hashlib.sha256()
    for name in KERNEL_MODULES:
        digest.update((root / f"{name}.py").read_bytes())
    cache = root / "__pycache__" if cache is None else Path(cache)
    stamp = cache / "kernel_sources.sha256"
    try:
        if stamp.read_text(encoding="ascii").strip() == digest.hexdigest():
            return False
    except OSError:
        pass
    removed = False
    try:
        cache.mkdir(parents=True, exist_ok=True)
        for name in KERNEL_MODULES:
            for path in list(cache.glob(f"{name}.*.nbi")) + list(cache.glob(f"{name}.*.nbc")):
                path.unlink()
                removed = True
        stamp.write_text(digest.hexdigest() + "\n", encoding="ascii")
    except OSError:  # another process got there first, or the folder became read-only: numba still checks files
        return removed
    return removed
