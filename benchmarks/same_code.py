"""Whether two versions of the kernels compiled to the same machine code:
``python benchmarks/same_code.py CACHE_A CACHE_B``.

CACHE_A and CACHE_B are two kernel caches (``cem_core.jit.CACHE_DIR`` of each version, e.g.
``$NUMBA_CACHE_DIR/cem-<digest>``) in which the same scenes were stepped. For every kernel
build cached in both (a kernel and its parts, as Numba names the file), the x86 instructions
of its object code (``objdump -d``, from binutils) are compared with the symbol names and
addresses taken out; a refactor that claims to leave a kernel's code alone shows it as
"same". Prints one line per build; no number here is asserted.
"""

from __future__ import annotations

import argparse
import pickle
import re
import subprocess
import tempfile
from pathlib import Path
from typing import Any

_BUILD = re.compile(r"^(?P<name>.+)-\d+\.py\d+\.(?P<index>\d+)\.nbc$")
"""A cached build's file: the kernel and its parts, its source line, Python, overload index."""


def _elf_images(value: Any, depth: int = 0) -> list[bytes]:
    """The ELF object files inside a cached build's unpickled payload."""
    if isinstance(value, bytes | bytearray):
        return [bytes(value)] if value[:4] == b"\x7fELF" else []
    if depth > 8 or not isinstance(value, tuple | list | dict):
        return []
    items = value.values() if isinstance(value, dict) else value
    return [image for item in items for image in _elf_images(item, depth + 1)]


def instructions(path: Path) -> list[str]:
    """The instructions of the cached build ``path``, without addresses or symbol names."""
    out: list[str] = []
    for image in _elf_images(pickle.loads(path.read_bytes())):
        with tempfile.NamedTemporaryFile(suffix=".o") as f:
            f.write(image)
            f.flush()
            listing = subprocess.run(
                ["objdump", "-d", "--no-show-raw-insn", f.name],
                capture_output=True,
                text=True,
                check=True,
            ).stdout
        for line in listing.splitlines():
            m = re.match(r"\s*[0-9a-f]+:\s+(.*)", line)
            if m:
                out.append(re.sub(r"#.*|<[^>]*>", "", m.group(1)).strip())
    return out


def builds(cache: Path) -> dict[str, Path]:
    """The cached builds of ``cache`` by kernel, parts and overload index."""
    found = {}
    for path in sorted(cache.glob("*/*.nbc")):
        m = _BUILD.match(path.name)
        if m:
            found[f"{path.parent.name.rsplit('_', 1)[0]}/{m['name']}.{m['index']}"] = path
    return found


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("cache_a", type=Path)
    ap.add_argument("cache_b", type=Path)
    a = ap.parse_args(argv)
    left, right = builds(a.cache_a), builds(a.cache_b)
    same = skipped = 0
    common = sorted(left.keys() & right.keys())
    for key in common:
        try:
            x, y = instructions(left[key]), instructions(right[key])
        except ModuleNotFoundError as e:  # a kernel defined in a test module, say
            print(f"{key:<70} skipped: {e}")
            skipped += 1
            continue
        same += x == y
        verdict = "same" if x == y else "differs"
        print(f"{key:<70} {len(x):>6} {len(y):>6}  {verdict}")
    compared = len(common) - skipped
    print(f"{same} of {compared} builds in both caches have the same instructions")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
