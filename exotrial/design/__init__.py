"""Planning a study in silico (exotrial-design): power and sample size from simulated studies
of the population calibrated against the paper, run as tasks on a Dask cluster."""
