"""auv-cosim orchestration in three floors: cosim (generic core), auv (the AUV system), study; then cli."""
