"""Running scenes: `simulate` and its `Result` (`jmpm.run.simulate`), batches of parameter sets
(`jmpm.run.batch`) and the settled initial state under gravity (`jmpm.run.geostatic`)."""
