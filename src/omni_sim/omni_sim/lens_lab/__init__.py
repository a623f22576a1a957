"""
Hard calibration scenes rendered through true lenses of other families than omni_calib's.

A sub-package on purpose: the bag generator's hash covers the top-level modules of omni_sim, and
nothing here renders a bag, so changing it re-renders no cached bag.
"""
