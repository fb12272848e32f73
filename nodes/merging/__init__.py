"""Aerial-ground map merging (AgriColMap, thesis chapter 4): grid maps, dense flow, voting, affine + CPD."""
