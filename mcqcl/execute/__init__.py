"""Running a study: the executors (local, Dask) that run the planned cells, the
runner that writes them, the tolerance and point-set quality passes, and
progress on stderr."""
