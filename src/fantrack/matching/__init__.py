"""Matching points into a frame: the engine interface, the compiled and the NumPy
engines, and the compiled kernel's runtime (threads, instruction set).
"""
