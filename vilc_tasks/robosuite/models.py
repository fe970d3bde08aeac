"""Deprecated name of :mod:`vilc_tasks.robosuite.mjcf` (the MJCF scene builders): importing it warns and gives that module."""
import sys
import warnings

from vilc_tasks.robosuite import mjcf

warnings.warn("vilc_tasks.robosuite.models is deprecated: import vilc_tasks.robosuite.mjcf", DeprecationWarning, stacklevel=2)
sys.modules[__name__] = mjcf
