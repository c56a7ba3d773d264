"""Command-line tools: lfd-learn, lfd-rollout, lfd-experiment."""
