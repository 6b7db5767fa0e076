# Benchmarks: not tests. Each prints `name: value` lines and accepts --json.
