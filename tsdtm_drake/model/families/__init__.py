"""Closed-form geometry of the unit families beside the topology files (tsdtm_drake/data/units/)."""
