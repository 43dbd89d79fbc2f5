"""Benchmarks: every solver on every problem, N runs each, in parallel processes or on a Dask cluster.

======================  ==================================================================
module                  job
======================  ==================================================================
:mod:`.records`         one run's result (a JSON line, schema ``vfopt.bench.run/1``), its key, its seed
:mod:`.store`           the JSON-lines file: append per run, resume, corrupt-line detection
:mod:`.config`          what to run: solvers (``name[:key=value...]`` or preset files), problem cases
:mod:`.partition`       ``--shard K/N`` of the runs, ``--cases A-B`` of each problem file
:mod:`.worker`          runs in a worker process: solve, measure, return the records
:mod:`.executors`       where tasks run: this process, a local process pool, a Dask cluster
:mod:`.runner`          chunks to the executor, the only writer of the results, resume, crash recovery
:mod:`.merge`           several benchmark directories (shards) into one, refusing disagreeing duplicates
:mod:`.ompl_log`        OMPL benchmark logs (read by ``ompl.tools.readBenchmarkLog``)
:mod:`.summary`         medians, interquartile ranges, success rates; Markdown and CSV
:mod:`.plots`           time, path length, switches and success-rate figures (matplotlib)
:mod:`.report`          all outputs regenerated from the JSON lines (``vfopt report``)
======================  ==================================================================

Quick use::

    from vfopt.bench.config import load_cases, parse_solvers
    from vfopt.bench.runner import BenchConfig, run_benchmark
    from vfopt.bench.report import write_report

    cases, failures = load_cases(["problems/random100.toml"])
    solvers = parse_solvers("astar,wastar-smooth,ompl-rrt")
    outcome = run_benchmark(cases, solvers, "out/bench", BenchConfig(runs=1, seed=0))
    write_report("out/bench")

The command line is ``vfopt bench`` and ``vfopt report`` (docs/bench.md).
"""
