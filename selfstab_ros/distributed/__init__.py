"""Fan-out past one process or machine on Dask: learning and what-if over many logs."""
