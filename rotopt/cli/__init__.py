"""The ``rotopt`` command line: ``compare`` (:mod:`rotopt.cli.compare`), ``simulate``
(:mod:`rotopt.cli.simulate`) and ``observe`` (:mod:`rotopt.cli.observe`), each module with the
files it writes. Errors exit with status 2 and one line, ``rotopt: error: ...``.

Compiled kernels are kept on disk between runs (JAX's persistent compilation cache, in
``$ROTOPT_CACHE_DIR`` or ``~/.cache/rotopt/jax``; ``ROTOPT_CACHE_DIR=off`` turns it off), so a
second run of a command with the same shapes skips compilation. Every program that took at least
:data:`CACHE_MIN_COMPILE_S` to compile is kept: the 0.5 s programs that sample each law family
of ``rotopt compare`` too (its warm runs 40.1-40.5 s with JAX's 1 s threshold, 35.2-35.9 s with
0.1 s; 32 files in the cache against 11). The cache is bounded (:data:`CACHE_MAX_BYTES`), which
also makes JAX read and write its entries under a file lock, so rotopt commands run at once on
one cache never read an entry another is still writing.
"""

import os
import sys
import time
from pathlib import Path

import jax

import rotopt
from rotopt.cli import bench, compare, observe, optimize, simulate
from rotopt.cli.common import Parser, fail

COMMANDS = {
    "compare": compare, "simulate": simulate, "observe": observe, "optimize": optimize, "bench": bench,
}  # fmt: skip


def build_parser() -> Parser:
    parser = Parser(prog="rotopt", description="Design and compare rotation laws of rotating SINS.")
    parser.add_argument("--version", action="version", version=f"rotopt {rotopt.__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for module in COMMANDS.values():
        module.add_parser(sub)
    return parser


CACHE_MIN_COMPILE_S = 0.1
"""Programs compiled faster than this, s, are not written to the persistent cache."""


CACHE_MAX_BYTES = 4 * 2**30
"""Bound of the persistent cache, bytes: beyond it JAX evicts the programs used least recently.
With a bound JAX takes a file lock (``filelock``) around every read and write of an entry;
without one it writes entries in place, unlocked, and a second process can read one half-written."""


def _stamp_access_times(folder: Path) -> None:
    """Give every cache entry without one an access-time file (entries written by rotopt before
    the cache was bounded have none, and JAX's eviction reads one for every entry)."""
    stamp = time.time_ns().to_bytes(8, "little")
    for entry in folder.glob("*-cache"):
        atime = entry.with_name(entry.name.removesuffix("-cache") + "-atime")
        if not atime.exists():
            atime.write_bytes(stamp)


def use_compilation_cache() -> Path | None:
    """Point JAX's persistent compilation cache at ``$ROTOPT_CACHE_DIR`` (default
    ``~/.cache/rotopt/jax``; ``off`` disables it), bounded by :data:`CACHE_MAX_BYTES` and so
    locked, and return the folder, or ``None`` when off."""
    where = os.environ.get("ROTOPT_CACHE_DIR", str(Path.home() / ".cache" / "rotopt" / "jax"))
    if where.strip().lower() in ("", "off", "0", "none"):
        return None
    folder = Path(where)
    if folder.is_dir():
        _stamp_access_times(folder)
    jax.config.update("jax_compilation_cache_dir", where)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", CACHE_MIN_COMPILE_S)
    jax.config.update("jax_compilation_cache_max_size", CACHE_MAX_BYTES)
    return folder


def main(argv=None) -> int:
    """Run the ``rotopt`` command line; returns the exit status (errors exit with status 2)."""
    args = build_parser().parse_args(argv)
    use_compilation_cache()
    try:
        return COMMANDS[args.command].run(args)
    except ValueError as err:
        fail(str(err))


if __name__ == "__main__":
    sys.exit(main())
