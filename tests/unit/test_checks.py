"""The shared checks and helpers: configs built from options, forwarded attributes."""
from dataclasses import dataclass

import pytest

from vilc_tasks.checks import UnknownOptionError, build_config
from vilc_tasks.forwarding import Forwarded


@dataclass
class _Config:
    a: int = 1
    b: float = 2.0


def test_build_config_from_instance_mapping_or_options():
    assert build_config("X", _Config) == _Config()
    assert build_config("X", _Config, {"a": 3}, {"b": 4.0}) == _Config(3, 4.0)
    assert build_config("X", _Config, _Config(5), {"b": 6.0}) == _Config(5, 6.0)
    with pytest.raises(UnknownOptionError, match=r"X: unknown option\(s\) \['c'\]; valid options are \['a', 'b'\]"):
        build_config("X", _Config, None, {"c": 1})
    with pytest.raises(TypeError, match="X config must be a _Config or a mapping, got int"):
        build_config("X", _Config, 7)


class _Inner:
    value = 3.0

    def double(self, x):
        return 2 * x


class _Outer:
    value = Forwarded("inner", "The inner value.")
    double = Forwarded("inner")
    missing = Forwarded("inner", default=False)

    def __init__(self):
        self.inner = _Inner()


def test_forwarded_reads_through_and_refuses_assignment():
    outer = _Outer()
    assert outer.value == 3.0 and outer.double(4) == 8 and outer.missing is False
    outer.inner.value = 5.0
    assert outer.value == 5.0
    assert _Outer.value.__doc__ == "The inner value."
    with pytest.raises(AttributeError, match="_Outer.value is read from inner"):
        outer.value = 1.0
