"""``python -m muscleopt``: the command line."""
from muscleopt import console

console()
