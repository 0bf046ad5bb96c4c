"""Starting and running one PETS run: flags, presets, the model registry, settings, the runner, and
the writers of its TensorBoard events and videos."""
