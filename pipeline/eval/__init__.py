"""Evaluation of the pipeline against ground truth: the only part of ``pipeline`` that may read the
simulator's truth (``sim``). Nothing outside ``pipeline.eval`` imports it."""
