"""Shared fixtures: configurations built from the packaged defaults."""

import pytest

from sitl.model.config import load_config


@pytest.fixture
def default_config():
    return load_config()


@pytest.fixture
def payload_config():
    return load_config(overrides={"payload": {"attached": True}})
