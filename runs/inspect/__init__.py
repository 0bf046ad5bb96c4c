"""Tools on a run's saved model: loading it, evaluate, video replay, the model-quality and rollout
checks, the benchmark, checkpoint conversion."""
