# Dask settings for the workers of a cluster that runs vfopt (docs/cluster.md): the ones
# `vfopt bench --executor dask` gives the LocalCluster it starts (vfopt.bench.executors.
# LOCAL_CLUSTER_CONFIG; a test keeps the two equal). Use it on every machine that starts a
# scheduler or workers:  DASK_CONFIG=docs/dask-workers.yaml .venv/bin/dask worker ...
distributed:
  worker:
    profile:
      enabled: false          # no statistical profiler sampling every thread each 10 ms
    memory:
      monitor-interval: 1s    # not every 100 ms
  admin:
    tick:
      interval: 1s            # not every 20 ms
    system-monitor:
      interval: 5s            # not every 500 ms
  nanny:
    pre-spawn-environ:
      MALLOC_TRIM_THRESHOLD_: null   # glibc's default, not Dask's 65536 (runs up to 6 % slower)
