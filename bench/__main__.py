"""``make bench``: run every ``bench/bench_*.py`` module's ``main()`` in turn.

Benchmarks report ratios against a named baseline run side by side in the same
process, never absolute timings asserted by a test.
"""

from __future__ import annotations

import importlib
import pkgutil
import sys
from pathlib import Path


def main() -> int:
    here = Path(__file__).parent
    names = sorted(m.name for m in pkgutil.iter_modules([str(here)]) if m.name.startswith("bench_"))
    only = set(sys.argv[1:])
    failed = 0
    for name in names:
        if only and name not in only and name.removeprefix("bench_") not in only:
            continue
        print(f"== {name}", flush=True)
        mod = importlib.import_module(f"bench.{name}")
        failed += int(mod.main() != 0)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
