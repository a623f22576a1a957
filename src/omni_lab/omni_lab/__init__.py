"""The lab: evaluation of the product graph on simulator bags (never imported by the product)."""
