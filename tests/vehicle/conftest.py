"""Fixtures the vehicle tests share: the bundled aircraft and the paper's sand."""

import pytest

import tiresoil_jax as ts


@pytest.fixture(scope="module")
def ac():
    return ts.load_aircraft("c130e_reference")


@pytest.fixture(scope="module")
def sand():
    return ts.bekker_soil("paper_sand")
