"""Campaigns and what is made of them: spec, plan, executors (local pool, Dask), resume, tidy tables,
the paper's figures, laboratory references and the inference of z* from wave speeds.

May import: every stage below it (core, engine, io, structure, protocols, elastic, experiments).
"""
