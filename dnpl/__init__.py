"""dnpl: an interpreter for Deep Neural Programs (Selyunin, Ratasich, Bartocci, Grosu)."""

__version__ = "0.1.0"
