"""Graph-wide launch and parameters, MCAP bag replay and record tools for the omni-vision AGV."""
