"""muscleopt: optimal fiber length and tendon slack length for scaled and
subject-specific musculoskeletal models (Modenese et al. 2016), without OpenSim."""

__version__ = "0.2.0.dev0"
