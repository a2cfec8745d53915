"""The studies: run specs and parallel execution, training data, the paper's sweeps and the studies beyond the paper."""
