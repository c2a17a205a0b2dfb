"""The parameter type words of a node's ``--help`` (``nodes.parameters.type_name``)."""

from __future__ import annotations

from array import array

import pytest

from nonplanar_safety.nodes.parameters import type_name


@pytest.mark.parametrize(
    ('value', 'name'),
    [
        (True, 'bool'),  # before integer: bool is an int subclass
        (3, 'integer'),
        (0.5, 'number'),
        ('uturn', 'string'),
        ([1.0, 2.0], 'list'),
        ((1, 2), 'list'),
        (array('d', [1.0]), 'list'),  # what rclpy gives for a double array
        (None, 'value'),
    ],
)
def test_type_name_is_the_help_word_of_the_default_type(value, name):
    assert type_name(value) == name
