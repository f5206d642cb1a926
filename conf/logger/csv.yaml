# metrics.csv-style scalars in the run directory: no account, no network.
name: csv
