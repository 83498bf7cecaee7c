"""Fitting the model to firings: the calibration and series 1 beside the thesis's Table 1."""
