"""Muscle path geometry: path points, wrapping, musculotendon length."""
