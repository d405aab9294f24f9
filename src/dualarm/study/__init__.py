"""What a user asks for: scenario files, studies (cases, metrics, results
folders) and parameter sweeps on a local process pool or a Dask cluster."""
