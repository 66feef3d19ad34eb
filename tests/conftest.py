"""Shared fixtures.  Tests run inside the environment of scripts/env.sh."""
from __future__ import annotations

import os
import random

# Every test session gets its own DDS domain so that parallel runs and stray
# nodes on this machine never cross-talk.  Set before anything imports rclpy.
os.environ.setdefault("ROS_DOMAIN_ID", str(random.Random(os.getpid()).randint(100, 199)))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
