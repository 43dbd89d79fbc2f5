from vfopt.cli import main

if __name__ == "__main__":  # not when a spawned worker process (a Dask LocalCluster) imports it
    raise SystemExit(main())
