"""Evaluation: the simulated teacher, metrics, sweeps, grasp trials, scenarios,
reports and the command line. The only package that wires the whole robot together."""
