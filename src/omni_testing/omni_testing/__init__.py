"""Test helpers for the omni-vision AGV graph: DDS isolation pytest plugin, node processes."""
