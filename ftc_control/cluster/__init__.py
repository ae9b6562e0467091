"""Studies on Dask distributed (``ftc sweep``, ``ftc montecarlo``): the engine."""
