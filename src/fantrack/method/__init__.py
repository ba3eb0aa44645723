"""The method's equations: prediction and the fan, candidates, evaluation, similarity,
sub-pixel refinement, reference windows and smoothing around a placed point.

One module per concept; the tracker in :mod:`fantrack.tracking` puts them together.
"""
