"""ManiSkill tests need mani-skill (the ``maniskill`` extra) and a Vulkan driver (``make vulkan``)."""
import pytest

pytest.importorskip("mani_skill")
