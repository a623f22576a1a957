"""Test helpers: DDS isolation pytest plugin and node process runners for the omni-vision AGV graph."""
