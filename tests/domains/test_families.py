"""The one table of domains (domains/families.py): every row resolves to real code, and the tables read
from it say the same as the rows."""

from __future__ import annotations

import importlib

import pytest

from domains.backends import BACKENDS, get_backend
from domains.families import (
    CUSTOM_FAMILY_OF_ROBOT,
    DOMAINS,
    FAMILIES,
    SCENE_FAMILIES,
    domain,
    scene_family,
)
from domains.panda import ROBOT_KINDS


def test_every_domain_has_a_backend_that_builds() -> None:
    for name, row in DOMAINS.items():
        module, cls = row.backend.split(":")
        assert callable(getattr(importlib.import_module(module), cls)), name
        assert BACKENDS[name] == row.backend
    assert get_backend("package") is get_backend("package")  # one instance per process


def test_every_family_is_a_domain_package_with_a_state_model() -> None:
    for name, fam in FAMILIES.items():
        assert DOMAINS[name].family is fam
        assert callable(importlib.import_module(fam.package).state_model)


def test_scene_families_and_robots_come_from_the_rows() -> None:
    assert SCENE_FAMILIES == ("transport", "cook", "regrasp", "custom")
    assert set(CUSTOM_FAMILY_OF_ROBOT) == set(ROBOT_KINDS)  # every robot a scene may name plans with a PDDL
    assert scene_family("custom", "mobile_panda").name == "cook"
    assert scene_family("regrasp", "panda").name == "regrasp"


def test_an_unknown_name_is_refused_naming_the_known_ones() -> None:
    with pytest.raises(KeyError, match="known: transport, cook, regrasp, custom, package, sleep"):
        domain("kitchen")
    with pytest.raises(KeyError, match="no PDDL domain for robot 'ur5'"):
        scene_family("custom", "ur5")
