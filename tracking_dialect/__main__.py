"""``python -m tracking_dialect install``: put the dialect where pymavlink's tools find it.

pymavlink's ``mavlogdump.py``, ``mavgraph.py`` and ``mavutil`` load a dialect by
name from ``pymavlink.dialects.v20``; without this one they show
TARGET_RELATIVE (511) as ``UNKNOWN_511``. Installing copies the generated module
(and its XML, for mavgen) into the pymavlink of the running interpreter;
``make`` does it for the project's virtual environment. Then::

    mavlogdump.py --dialect tracking out/demo/record/flight.tlog
    MAVLINK20=1 mavgraph.py --dialect tracking out/demo/record/flight.tlog TARGET_RELATIVE.x
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def install() -> Path:
    """Copy ``tracking.py`` into ``pymavlink/dialects/v20``; returns where it went."""
    import pymavlink.dialects.v20 as v20

    target = Path(v20.__path__[0])
    shutil.copyfile(HERE / "tracking.py", target / "tracking.py")
    shutil.copyfile(HERE / "message_definitions" / "tracking.xml", target / "tracking.xml")
    return target / "tracking.py"


def main(argv: list[str]) -> int:
    if argv != ["install"]:
        print(__doc__.strip().splitlines()[0], file=sys.stderr)
        return 2
    print(f"installed {install()}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
