"""The applications built on the co-simulation core (cosim/): the command line, the paper-reproduction report,
sweeps, SSP export and import, benchmarks and the accuracy-cost table, block certification and the block catalog.
They use the core's public functions (scenario, plan, master, kernel) and are never imported by it."""
