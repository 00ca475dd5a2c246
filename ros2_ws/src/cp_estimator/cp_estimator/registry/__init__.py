"""What the estimator is told about the world, from YAML files: ``vehicles`` (per vehicle id its wheelbase, body and axles)."""
