"""Tracking: the tracker as orchestration, its per-point state and record, judging,
recovery (correction, search, asking), groups, bodies and neighbours, and re-tracking.
"""
