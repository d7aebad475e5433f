"""Stage 05's reading of the runs, one concern a module: runs, style, curves, tables, evidence, videos, markdown.

A domain's figures.py reads runs through report.runs (Run, best_seed).
"""
