"""Suite-wide test settings.

Hypothesis deadlines are off: the suite runs on 2 shared cores beside other
jobs, and a per-example wall-clock deadline there measures the machine, not
the code. Example counts stay at Hypothesis' default. Under CI (``CI`` set)
the examples are derandomised, so a submission's verdict does not depend on a
draw; local runs keep exploring new examples every time.

``async def`` tests run on a fresh event loop each (no asyncio plugin is
installed); they drive simulated time or real loopback sockets. A task the
test leaves behind gets the service's bounded stop, and one that will not stop
fails the test (``StuckTasksError``) instead of hanging the run; a test that
hangs anyway is ended by pytest-timeout's ``thread`` method, which prints every
thread's stack and exits.
"""

from __future__ import annotations

import inspect
import os

import pytest
from hypothesis import settings

from companion.adapters.aio import run_bounded

settings.register_profile("companion", deadline=None, derandomize=bool(os.environ.get("CI")))
settings.load_profile("companion")


@pytest.hookimpl(tryfirst=True)
def pytest_pyfunc_call(pyfuncitem: pytest.Function) -> bool | None:
    if inspect.iscoroutinefunction(pyfuncitem.obj):
        names = pyfuncitem._fixtureinfo.argnames
        kwargs = {name: pyfuncitem.funcargs[name] for name in names}
        run_bounded(pyfuncitem.obj(**kwargs), strict=True)
        return True
    return None
