"""The stress suite: scenes at signalized junctions (generate) and the failure search (search).

``junctions`` enumerates a network's signalized junctions and the ego's approaches through them,
``timing`` times the ego's arrival against the signal program, ``generate`` writes scenario files,
``search`` looks for adversary settings under which a planner still collides.
"""
