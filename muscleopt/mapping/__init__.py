"""Mapping the reference's normalized operating range onto a target
(Modenese et al. 2016): spanned coordinates, pose designs, reference sampling,
the least-squares fit."""
