"""Experiments of the seed paper on our data: metrics, baselines, reports."""
