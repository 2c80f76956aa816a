"""Suite-wide test settings.

Hypothesis deadlines are off: the suite runs on 2 shared cores beside other
jobs, and a per-example wall-clock deadline there measures the machine, not
the code. Example counts stay at Hypothesis' default. Under CI (``CI`` set)
the examples are derandomised, so a submission's verdict does not depend on a
draw; local runs keep exploring new examples every time.

``async def`` tests run on a fresh event loop each (no asyncio plugin is
installed); they drive simulated time or real loopback sockets.
"""

from __future__ import annotations

import asyncio
import inspect
import os

import pytest
from hypothesis import settings

settings.register_profile("companion", deadline=None, derandomize=bool(os.environ.get("CI")))
settings.load_profile("companion")


@pytest.hookimpl(tryfirst=True)
def pytest_pyfunc_call(pyfuncitem: pytest.Function) -> bool | None:
    if inspect.iscoroutinefunction(pyfuncitem.obj):
        names = pyfuncitem._fixtureinfo.argnames
        kwargs = {name: pyfuncitem.funcargs[name] for name in names}
        asyncio.run(pyfuncitem.obj(**kwargs))
        return True
    return None
