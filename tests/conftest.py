"""Test set-up shared by every tier."""

import research  # noqa: F401  (selects the offscreen GL backend before anything imports mujoco)
