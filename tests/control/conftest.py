import pytest

from mavhil.airframe import G, load_airframe


@pytest.fixture(scope="session")
def quad():
    return load_airframe("quad-1250")


@pytest.fixture(scope="session")
def hover_thrust(quad):
    return quad.mass * G
