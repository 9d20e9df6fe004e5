"""auv-cosim orchestration in three floors: cosim (generic core), auv (the AUV system), study; then cli."""

#: the distribution's version (pyproject.toml reads it from here)
__version__ = "0.1.0"
