"""Deprecated name of :mod:`vilc_tasks.robosuite.base` (the robosuite task base classes): importing it warns and gives that module."""
import sys
import warnings

from vilc_tasks.robosuite import base

warnings.warn("vilc_tasks.robosuite.scene is deprecated: import vilc_tasks.robosuite.base", DeprecationWarning, stacklevel=2)
sys.modules[__name__] = base
