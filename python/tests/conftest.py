"""Fixtures shared by the test files: scenario 1 and its one solve with the
default options (every file that needs a solved scenario 1 reads this one).
"""

from pathlib import Path

import pytest

import ctp

SC1 = Path(__file__).resolve().parents[2] / "scenarios" / "scenario1.json"


@pytest.fixture(scope="session")
def scenario1():
    return ctp.Scenario.load(SC1)


@pytest.fixture(scope="session")
def result1(scenario1):
    return ctp.solve(scenario1)
