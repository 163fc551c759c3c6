"""Test-session setup that must happen before any test module imports mujoco (torchrl does)."""

import os
import sys

if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")  # headless offscreen rendering (stills, videos)
