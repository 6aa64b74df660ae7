"""Exoskeleton-biped walking control: Liu, Audu, Triolo & Quinn (Front. Robot. AI 2021) in MuJoCo."""

import os

# Offscreen rendering on machines without a display uses OSMesa (Debian: libosmesa6).
# MuJoCo reads this when it is first imported, so it is set before anything imports it.
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "osmesa"
