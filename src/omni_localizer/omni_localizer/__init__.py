"""Two-landmark omni-vision pose solving, the localizer node and bag evaluation."""
