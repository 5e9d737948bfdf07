"""Shared fixtures."""

import matplotlib
import pytest

matplotlib.use("Agg")


@pytest.fixture
def paper():
    """The paper's device spec."""
    import cablehaptics as ch

    return ch.paper_device()


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    import matplotlib.pyplot as plt

    plt.close("all")
