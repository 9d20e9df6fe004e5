"""The study: the reproduction of the paper (jobs, tables, drift, figures, report) and the bench."""
