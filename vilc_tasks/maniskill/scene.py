"""Deprecated name of :mod:`vilc_tasks.maniskill.base` (the maniskill task base classes): importing it warns and gives that module."""
import sys
import warnings

from vilc_tasks.maniskill import base

warnings.warn("vilc_tasks.maniskill.scene is deprecated: import vilc_tasks.maniskill.base", DeprecationWarning, stacklevel=2)
sys.modules[__name__] = base
