"""The cohort: many targets scaled from one reference (batch), and the cache of
reference plans they share."""
