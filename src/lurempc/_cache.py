"""A per-user disk cache for compiled code (the online SDP solver, the NMPC's functions) (internal).

Entries live in ``$LUREMPC_CACHE_DIR``, else ``$XDG_CACHE_HOME/lurempc``, else
``~/.cache/lurempc``, one folder per key (a SHA-256 of everything that changes the built
files: the sources, the numbers, the compiler, its flags, the library versions). An entry is
built in a temporary folder beside it and renamed into place, so concurrent processes never
see half an entry (the first rename wins, the others use it); its files are listed with their
SHA-256 in ``entry.json`` and checked on every use, so a corrupted or truncated entry is
rebuilt, never loaded. Links are never followed.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path

from ._logging import LOGGER

__all__ = ["ENV_VAR", "cache_root", "cache_key", "cached_entry", "c_compiler", "compile_shared_library"]

ENV_VAR = "LUREMPC_CACHE_DIR"
"""Environment variable naming the cache folder (it is created if missing)."""

ENTRY_FILE = "entry.json"
COMPILE_TIMEOUT = 300.0
"""Seconds a C compilation may take before it is abandoned (then the uncompiled path is used)."""


def cache_root() -> Path:
    """The cache folder (created, mode 0700, if it does not exist)."""
    if os.environ.get(ENV_VAR):
        root = Path(os.environ[ENV_VAR])
    elif os.environ.get("XDG_CACHE_HOME"):
        root = Path(os.environ["XDG_CACHE_HOME"]) / "lurempc"
    else:
        root = Path.home() / ".cache" / "lurempc"
    root.mkdir(parents=True, exist_ok=True, mode=0o700)
    return root


def cache_key(*parts: str | bytes) -> str:
    """A SHA-256 hex digest of the parts (each length-prefixed, so the split is unambiguous)."""
    h = hashlib.sha256()
    for p in parts:
        b = p.encode("utf-8") if isinstance(p, str) else p
        h.update(len(b).to_bytes(8, "little"))
        h.update(b)
    return h.hexdigest()


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _valid(entry: Path, names: Iterable[str]) -> bool:
    """Whether ``entry`` is a complete, unmodified entry holding ``names``."""
    meta = entry / ENTRY_FILE
    if entry.is_symlink() or not entry.is_dir() or meta.is_symlink() or not meta.is_file():
        return False
    try:
        listed = json.loads(meta.read_text(encoding="utf-8"))["files"]
        return all(
            not (entry / n).is_symlink() and (entry / n).is_file() and _digest(entry / n) == listed[n] for n in names
        )
    except (OSError, ValueError, KeyError, TypeError):
        return False


def cached_entry(kind: str, key: str, names: list[str], build: Callable[[Path], None]) -> Path:
    """The folder of a cache entry holding ``names``, built by ``build(folder)`` if missing or corrupt.

    Parameters
    ----------
    kind : str
        A subfolder per kind of entry (e.g. ``"qih"``, ``"ipm33"``).
    key : str
        From :func:`cache_key`.
    names : list of str
        The files ``build`` must write into the folder it is given.
    build : callable
        Writes the files; an exception propagates and leaves no entry.
    """
    base = cache_root() / kind
    base.mkdir(exist_ok=True, mode=0o700)
    entry = base / key
    if _valid(entry, names):
        LOGGER.debug("cache hit %s/%s", kind, key[:12])
        return entry
    if entry.exists() or entry.is_symlink():
        LOGGER.warning("cache entry %s/%s is incomplete or corrupted: rebuilding it", kind, key[:12])
        _remove(entry)
    tmp = Path(tempfile.mkdtemp(dir=base, prefix=f".{key[:12]}-"))
    try:
        build(tmp)
        files = {n: _digest(tmp / n) for n in names}
        (tmp / ENTRY_FILE).write_text(json.dumps({"files": files}), encoding="utf-8")
        try:
            os.rename(tmp, entry)
        except OSError:  # another process won the race: use its entry if it is valid
            if not _valid(entry, names):
                raise
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return entry


def _remove(path: Path) -> None:
    with contextlib.suppress(OSError):
        if path.is_symlink() or path.is_file():
            path.unlink()
        else:
            shutil.rmtree(path)


def c_compiler() -> str | None:
    """The first C compiler found on PATH (``$CC`` first), or None."""
    for name in filter(None, (os.environ.get("CC"), "gcc", "clang", "cc")):
        found = shutil.which(name)
        if found:
            return found
    return None


def compile_shared_library(
    source: Path, target: Path, *, flags: list[str] | None = None, compiler: str | None = None
) -> None:
    """Compile one C file into a shared library; raise RuntimeError with the compiler's message on failure."""
    cc = compiler or c_compiler()
    if cc is None:
        raise RuntimeError("no C compiler found (gcc, clang, cc or $CC)")
    cmd = [cc, "-shared", "-fPIC", *(flags or ["-O2"]), "-o", str(target), str(source)]
    if sys.platform == "darwin":  # pragma: no cover - not the CI platform
        cmd.insert(1, "-undefined")
        cmd.insert(2, "dynamic_lookup")
    LOGGER.info("compiling %s with %s", source.name, Path(cc).name)
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=COMPILE_TIMEOUT, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise RuntimeError(f"the C compiler could not run: {exc}") from exc
    if done.returncode != 0:
        raise RuntimeError(f"the C compiler failed: {done.stderr.strip()[:2000]}")
