"""Shared plumbing for the omni-vision AGV nodes (parameters, images, diagnostics, QoS, bags)."""
