"""The ManiSkill tests need the ``maniskill`` extra (mani-skill) and a Vulkan driver (``make vulkan``).

Without mani-skill installed nothing here can run, so the folder is not collected (a module-level
``pytest.importorskip`` in a conftest is an error, not a skip).
"""
import importlib.util

if importlib.util.find_spec("mani_skill") is None:
    collect_ignore_glob = ["test_*.py"]
