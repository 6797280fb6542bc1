#!/usr/bin/env python3
"""A compiler wrapper (verilated.mk's ``OBJCACHE``) that keeps Verilator's runtime objects for the tests.

Every cocotb build folder compiles the same four files of Verilator's runtime (``verilated.cpp``,
``verilated_dpi.cpp``, ``verilated_vpi.cpp``, ``verilated_threads.cpp``) with the same command:
about 11 s of CPU a build at -O1. They include Verilator's headers only (their ``.d`` files say
so), so one compile serves every build with the same command. tests/conftest.py sets
``OBJCACHE`` to this script and ``FAMNN_OBJCACHE_DIR`` to the cache folder.

``objcache.py CXX ARGS...`` runs ``CXX ARGS...`` unless the source (the last argument) is one of
those four files in ``$VERILATOR_ROOT/include``; then the object and its ``.d`` come from the cache
when an entry for the same command, source, headers (those under the source's folder) and compiler
exists, and go into it otherwise. Any
other compile (the design's own files, cocotb's ``verilator.cpp``, which includes ``Vtop.h``)
runs unchanged. Only the standard library: make runs it with the ``python3`` on PATH.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

RUNTIME = ("verilated.cpp", "verilated_dpi.cpp", "verilated_vpi.cpp", "verilated_threads.cpp")


def cacheable(argv: list[str]) -> Path | None:
    """The runtime source that ``argv`` compiles to an object, or None."""
    root = os.environ.get("VERILATOR_ROOT")
    if not root or "-c" not in argv or "-o" not in argv or not argv[-1].endswith(".cpp"):
        return None
    src = Path(argv[-1])
    if src.name not in RUNTIME or src.parent.resolve() != (Path(root) / "include").resolve():
        return None
    return src


def key(argv: list[str], src: Path) -> str:
    """The entry of ``argv`` compiling ``src``: the command, the source, the headers beside it (a
    Verilator whose headers changed and its .cpp not makes a new entry) and the compiler."""
    h = hashlib.sha256("\0".join(argv).encode())
    h.update(src.read_bytes())
    for header in sorted(src.parent.rglob("*.h")):
        h.update(f"\0{header.relative_to(src.parent)}\0".encode())
        h.update(header.read_bytes())
    cxx = shutil.which(argv[0])
    if cxx:  # a compiler installed again invalidates the entries it made
        st = Path(cxx).resolve().stat()
        h.update(f"{Path(cxx).resolve()}:{st.st_size}:{st.st_mtime_ns}".encode())
    return h.hexdigest()[:24]


def main(argv: list[str]) -> int:
    src = cacheable(argv)
    cache = os.environ.get("FAMNN_OBJCACHE_DIR")
    if src is None or not cache:
        return subprocess.call(argv)
    obj = Path(argv[argv.index("-o") + 1])
    dep = obj.with_suffix(".d")
    entry = Path(cache) / key(argv, src)
    if (entry / "obj").is_file() and (entry / "dep").is_file():
        shutil.copyfile(entry / "obj", obj)
        shutil.copyfile(entry / "dep", dep)
        return 0
    rc = subprocess.call(argv)
    if rc == 0 and obj.is_file() and dep.is_file():
        # Made beside the entry and renamed into place, so another process never sees half an entry.
        Path(cache).mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(dir=cache, prefix=".new-"))
        shutil.copyfile(obj, tmp / "obj")
        shutil.copyfile(dep, tmp / "dep")
        try:
            tmp.rename(entry)
        except OSError:  # another process made the entry first
            shutil.rmtree(tmp, ignore_errors=True)
    return rc


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
