"""Base layer: where the project's files are, atomic writes, the compile cache, the validated config, the run-log schema."""
