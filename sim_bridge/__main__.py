"""``python -m sim_bridge``: the same as the ``sim-bridge`` command."""

from sim_bridge.cli import main

raise SystemExit(main())
