"""Shared plumbing for the omni-vision AGV nodes: parameter declaration with ranges, image conversion, diagnostics, QoS and MCAP bag IO."""
