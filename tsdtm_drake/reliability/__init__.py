"""Stage 3b: deployment reliability: uncertain inputs and faults as data, one sample to its outcome, the Monte Carlo study on Dask."""
