"""The manifest's light styles (leafcube.sidecar.manifest.LightStyle): round trip and field-naming refusals."""

from __future__ import annotations

from typing import Any

import pytest

from leafcube.errors import SidecarError
from leafcube.sidecar.manifest import LightStyle


def test_dict_round_trip() -> None:
    style = LightStyle(32, "abc", False, ("x", "y"))
    data = style.to_dict()
    assert data == {"style": 32, "pattern": "abc", "startsOn": False, "targetnames": ["x", "y"]}
    assert LightStyle.from_dict(data) == style


@pytest.mark.parametrize(
    ("data", "words"),
    [
        ({"style": 0, "pattern": "m", "startsOn": True, "targetnames": []}, ("lightStyle.style", "found 0")),
        ({"style": 64, "pattern": "m", "startsOn": True, "targetnames": []}, ("lightStyle.style", "1..63")),
        ({"style": True, "pattern": "m", "startsOn": True, "targetnames": []}, ("lightStyle.style",)),
        ({"style": 1, "pattern": "", "startsOn": True, "targetnames": []}, ("lightStyle.pattern", "a..z")),
        ({"style": 1, "pattern": "mA", "startsOn": True, "targetnames": []}, ("lightStyle.pattern", "'mA'")),
        ({"style": 1, "pattern": "m", "startsOn": 1, "targetnames": []}, ("lightStyle.startsOn",)),
        ({"style": 1, "pattern": "m", "startsOn": True, "targetnames": "x"}, ("lightStyle.targetnames",)),
        ({"style": 1, "pattern": "m", "startsOn": True, "targetnames": [1]}, ("lightStyle.targetnames",)),
        ({"style": 1, "pattern": "m", "startsOn": True}, ("lightStyle.targetnames", "missing")),
        ([], ("lightStyle", "object")),
    ],
)
def test_from_dict_refuses(data: Any, words: tuple[str, ...]) -> None:
    with pytest.raises(SidecarError) as info:
        LightStyle.from_dict(data)
    for word in words:
        assert word in str(info.value), str(info.value)
