"""Running scenes: `simulate`, runs in chunks and runs compiled ahead of time (`jmpm.run.simulate`),
the compiled time loop, its checks and its `Result` (`jmpm.run.engine`), batches of parameter sets
(`jmpm.run.batch`) and the settled initial state under gravity (`jmpm.run.geostatic`)."""
