"""``compass.config``: the YAML reader every config file goes through."""

from __future__ import annotations

from compass.config import parse_yaml


def test_numbers_in_exponent_form_are_numbers():
    assert parse_yaml("a: 1e9\nb: -2E-3\nc: 3\nd: .5\ne: name") == {
        "a": 1e9,
        "b": -0.002,
        "c": 3,
        "d": 0.5,
        "e": "name",
    }
