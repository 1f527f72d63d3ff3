"""Concepts: open-ended category learners (incremental Naive Bayes, instance-based, MLDA). They see histograms, never clouds."""
