"""Embedded helper of the demo FMU; a different FMU embeds another module with this same name."""
GAIN = 2.0
