"""Suite-wide test settings.

Hypothesis deadlines are off: the suite runs on 2 shared cores beside other
jobs, and a per-example wall-clock deadline there measures the machine, not
the code. Example counts stay at Hypothesis' default.
"""

from hypothesis import settings

settings.register_profile("companion", deadline=None)
settings.load_profile("companion")
