"""Deprecated name of :mod:`vilc_tasks.agents.penn` (the PENN ensemble): importing it warns and gives that module."""
import sys
import warnings

from vilc_tasks.agents import penn

warnings.warn("vilc_tasks.agents.models is deprecated: import vilc_tasks.agents.penn", DeprecationWarning, stacklevel=2)
sys.modules[__name__] = penn
