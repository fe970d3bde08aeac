"""Deprecated name of :mod:`vilc_tasks.maniskill.robots` (the ManiSkill robot definitions): importing it warns and gives that module."""
import sys
import warnings

from vilc_tasks.maniskill import robots

warnings.warn("vilc_tasks.maniskill.agents is deprecated: import vilc_tasks.maniskill.robots", DeprecationWarning, stacklevel=2)
sys.modules[__name__] = robots
