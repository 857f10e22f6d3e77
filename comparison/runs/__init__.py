"""Running engines: the run driver and run directories, the engine registry and its
options, Dask sweeps.  Uses ``comparison.measure``."""
