"""Passive calibration: the model's passive joint moments, measured passive
moments (data sets), and the fit of the passive force-length curves to them."""
