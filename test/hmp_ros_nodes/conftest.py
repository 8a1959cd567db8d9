"""Fixtures of the node tests."""

import pytest
import rclpy


@pytest.fixture
def context():
    """A private rclpy context per test, so nodes of one test never see another's."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    ctx.try_shutdown()
